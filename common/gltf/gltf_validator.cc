#include "common/gltf/gltf_validator.h"

#include <cstdio>
#include <filesystem>

#include "absl/strings/str_cat.h"

namespace avatar::gltf {

absl::StatusOr<nlohmann::json> RunGltfValidator(const std::string& file) {
  const std::string validator_dir =
      std::string(AVATAR_GLTF_SOURCE_DIR) + "/third_party/npm/node_modules/gltf-validator";
  if (!std::filesystem::exists(validator_dir + "/index.js")) {
    return absl::FailedPreconditionError(absl::StrCat(
        "glTF-Validator not installed at ", validator_dir, ": run scripts/fetch_assets (needs npm)"));
  }
  const std::string cmd = absl::StrCat(AVATAR_GLTF_NODE, " '", AVATAR_GLTF_VALIDATOR_SCRIPT, "' '",
                                       validator_dir, "' '", file, "' 2>&1");
  FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) {
    return absl::FailedPreconditionError(absl::StrCat("cannot run node (", AVATAR_GLTF_NODE,
                                                      "): install nodejs"));
  }
  std::string out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  const int rc = pclose(p);
  if (rc != 0) {
    return absl::InternalError(absl::StrCat("validator run failed (exit ", rc,
                                            ", is node installed?): ", out));
  }
  nlohmann::json report = nlohmann::json::parse(out, nullptr, false);
  if (report.is_discarded()) return absl::InternalError(absl::StrCat("validator output is not JSON: ", out));
  return report;
}

}  // namespace avatar::gltf

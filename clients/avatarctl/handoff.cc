// avatarctl's half of embedded.h: no backend libraries; the command lines that need them
// run in avatarctl-embedded.
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "clients/avatarctl/cli_args.h"
#include "clients/avatarctl/embedded.h"
#include "clients/avatarctl/local_commands.h"

namespace avatar {
namespace {

constexpr char kEmbeddedBinary[] = "avatarctl-embedded";

std::string EmbeddedBinaryPath() {
  if (const char* env = std::getenv("AVATARCTL_EMBEDDED"); env != nullptr && *env != '\0') {
    return env;
  }
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return kEmbeddedBinary;  // execv then fails with a message naming it
  return (self.parent_path() / kEmbeddedBinary).string();
}

absl::Status NotInThisBinary(const std::string& what) {
  return absl::UnimplementedError(absl::StrCat(what, " is in avatarctl-embedded only"));
}

}  // namespace

bool EmbeddedServerAvailable() { return false; }

void InitProcess() {}

absl::StatusOr<std::unique_ptr<EmbeddedServer>> StartEmbeddedServer(const std::string&) {
  return NotInThisBinary("the embedded server");
}

int RunLocalCommand(const std::string& command, const std::vector<std::string>&) {
  cli::PrintError(NotInThisBinary(absl::StrCat("the local command ", command)));
  return cli::kExitUsage;
}

int HandOff(const std::vector<std::string>& args) {
  const std::string path = EmbeddedBinaryPath();
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(path.c_str()));
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  execv(path.c_str(), argv.data());
  const int err = errno;
  cli::PrintError(absl::UnimplementedError(absl::StrCat(
      "this command needs the embedded server or a local command, which run in ", path,
      ", and that cannot be run: ", std::strerror(err),
      " (install avatarctl-embedded next to avatarctl or set $AVATARCTL_EMBEDDED, or pass "
      "--server=HOST:PORT)")));
  return cli::kExitUsage;
}

}  // namespace avatar

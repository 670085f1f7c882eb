#include "services/appearance/avatar_head.h"

#include <cstring>

#include "absl/strings/str_cat.h"
#include "common/head/template_head.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {
constexpr char kMagic[4] = {'A', 'V', 'H', 'D'};
constexpr uint32_t kVersion = 1;
}  // namespace

std::string SerializeHeadPositions(const Eigen::Matrix3Xf& positions) {
  const uint32_t n = static_cast<uint32_t>(positions.cols());
  std::string out(kMagic, 4);
  out.append(reinterpret_cast<const char*>(&kVersion), 4);
  out.append(reinterpret_cast<const char*>(&n), 4);
  out.append(reinterpret_cast<const char*>(positions.data()), sizeof(float) * 3 * n);
  return out;
}

absl::StatusOr<Eigen::Matrix3Xf> ParseHeadPositions(const std::string& bytes,
                                                    int expected_vertices) {
  if (bytes.size() < 12 || std::memcmp(bytes.data(), kMagic, 4) != 0) {
    return absl::DataLossError("head positions: not an AVHD object");
  }
  uint32_t version = 0, n = 0;
  std::memcpy(&version, bytes.data() + 4, 4);
  std::memcpy(&n, bytes.data() + 8, 4);
  if (version != kVersion) return absl::DataLossError(absl::StrCat("head positions: version ", version));
  if (static_cast<int>(n) != expected_vertices || bytes.size() != 12 + sizeof(float) * 3 * n) {
    return absl::DataLossError(absl::StrCat("head positions: ", n, " vertices in ", bytes.size(),
                                            " bytes; the template has ", expected_vertices));
  }
  Eigen::Matrix3Xf p(3, n);
  std::memcpy(p.data(), bytes.data() + 12, sizeof(float) * 3 * n);
  if (!p.allFinite()) return absl::DataLossError("head positions: non-finite values");
  return p;
}

absl::StatusOr<head::HeadMesh> LoadJobHead(const StageContext& ctx) {
  ASSIGN_OR_RETURN(head::HeadMesh mesh, head::LoadTemplateHead());
  auto key = ctx.Input("geometry.positions");
  if (!key.ok()) return mesh;
  ASSIGN_OR_RETURN(std::string bytes, ctx.store->Get(*key));
  ASSIGN_OR_RETURN(mesh.positions, ParseHeadPositions(bytes, mesh.num_vertices()));
  return mesh;
}

}  // namespace avatar

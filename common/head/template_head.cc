#include "common/head/template_head.h"

#include <cstdlib>
#include <filesystem>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/head/face_topology.h"
#include "common/util/status_macros.h"

#ifndef AVATAR_HEAD_REPO_DIR
#define AVATAR_HEAD_REPO_DIR ""
#endif

namespace avatar::head {
namespace {

constexpr float kMetresPerCentimetre = 0.01f;

absl::Status Positive(float v, const char* name) {
  if (!(v > 0.f)) {
    return absl::InvalidArgumentError(absl::StrCat("SkullOptions.", name, " must be > 0, got ", v));
  }
  return absl::OkStatus();
}

// For each vertex, the vertex nearest to its X mirror image (brute force: a few thousand).
std::vector<int> MirrorMap(const Eigen::Matrix3Xf& p) {
  const int n = static_cast<int>(p.cols());
  std::vector<int> mirror(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3f q(-p(0, i), p(1, i), p(2, i));
    int best = i;
    float best_d = std::numeric_limits<float>::max();
    for (int j = 0; j < n; ++j) {
      const float d = (p.col(j) - q).squaredNorm();
      if (d < best_d) { best_d = d; best = j; }
    }
    mirror[i] = best;
  }
  return mirror;
}

}  // namespace

absl::Status SkullOptions::Validate() const {
  RETURN_IF_ERROR(Positive(cranium_half_width_m, "cranium_half_width_m"));
  RETURN_IF_ERROR(Positive(cranium_half_height_m, "cranium_half_height_m"));
  RETURN_IF_ERROR(Positive(cranium_front_m, "cranium_front_m"));
  RETURN_IF_ERROR(Positive(cranium_back_m, "cranium_back_m"));
  RETURN_IF_ERROR(Positive(jaw_half_width_m, "jaw_half_width_m"));
  RETURN_IF_ERROR(Positive(jaw_half_height_m, "jaw_half_height_m"));
  RETURN_IF_ERROR(Positive(jaw_half_depth_m, "jaw_half_depth_m"));
  RETURN_IF_ERROR(Positive(neck_radius_m, "neck_radius_m"));
  if (std::abs(cranium_centre_z_m - neck_axis_z_m) >= neck_radius_m) {
    return absl::InvalidArgumentError(
        "SkullOptions: the neck cylinder must contain the cranium centre (|centre_z - "
        "neck_axis_z| < neck_radius_m)");
  }
  if (neck_bottom_y_m >= cranium_centre_y_m) {
    return absl::InvalidArgumentError("SkullOptions.neck_bottom_y_m must be below the cranium centre");
  }
  if (ear_height_m < 0.f) {
    return absl::InvalidArgumentError("SkullOptions.ear_height_m must be >= 0");
  }
  if (rings < 4 || rings > 200) {
    return absl::InvalidArgumentError(absl::StrCat("SkullOptions.rings must be in [4, 200], got ", rings));
  }
  if (ring_subdivision < 0 || ring_subdivision > 8) {
    return absl::InvalidArgumentError(
        absl::StrCat("SkullOptions.ring_subdivision must be in [0, 8], got ", ring_subdivision));
  }
  return absl::OkStatus();
}

absl::Status TemplateOptions::Validate() const { return skull.Validate(); }

absl::StatusOr<std::string> ResolveCanonicalMeshPath() {
  namespace fs = std::filesystem;
  std::vector<std::string> tried;
  auto check = [&](const fs::path& dir) -> bool {
    const fs::path p = dir / kCanonicalMeshFile;
    tried.push_back(p.string());
    std::error_code ec;
    return fs::is_regular_file(p, ec);
  };
  std::vector<fs::path> dirs;
  if (const char* env = std::getenv("AVATAR_ASSETS_DIR"); env != nullptr && *env != '\0') {
    dirs.emplace_back(env);
  }
  dirs.emplace_back(fs::path("third_party") / "assets");
  if (std::string(AVATAR_HEAD_REPO_DIR).size() > 0) {
    dirs.emplace_back(fs::path(AVATAR_HEAD_REPO_DIR) / "third_party" / "assets");
  }
  dirs.emplace_back("/usr/local/share/avatar/assets");
  dirs.emplace_back("/usr/share/avatar/assets");
  for (const auto& d : dirs) {
    if (check(d)) return (d / kCanonicalMeshFile).string();
  }
  return absl::NotFoundError(absl::StrCat(
      kCanonicalMeshFile, " not found (tried ", absl::StrJoin(tried, ", "),
      "): run scripts/fetch_assets, or set AVATAR_ASSETS_DIR"));
}

absl::StatusOr<HeadMesh> BuildTemplateHead(const CanonicalFaceMesh& canonical,
                                           const SkullOptions& skull) {
  RETURN_IF_ERROR(skull.Validate());
  if (canonical.positions_cm.cols() != topo::kNumCanonicalVertices ||
      canonical.triangles.cols() != topo::kNumCanonicalTriangles) {
    return absl::InvalidArgumentError(absl::StrCat(
        "canonical mesh has ", canonical.positions_cm.cols(), " vertices and ",
        canonical.triangles.cols(), " triangles; the template needs MediaPipe's ",
        topo::kNumCanonicalVertices, "/", topo::kNumCanonicalTriangles,
        " topology (check third_party/assets.lock)"));
  }
  HeadMesh mesh;
  mesh.num_canonical = topo::kNumCanonicalVertices;
  mesh.positions = canonical.positions_cm * kMetresPerCentimetre;
  mesh.uvs.resize(2, canonical.uvs.cols());
  mesh.uvs.row(0) = (canonical.uvs.row(0).array() * kFaceUvScale + kFaceUvOffsetU).matrix();
  mesh.uvs.row(1) = (canonical.uvs.row(1).array() * kFaceUvScale + kFaceUvOffsetV).matrix();
  mesh.triangles = canonical.triangles;
  RETURN_IF_ERROR(CloseHead(skull, &mesh));
  if (skull.tongue) RETURN_IF_ERROR(AddTongue(&mesh));
  mesh.mirror = MirrorMap(mesh.positions);
  RETURN_IF_ERROR(LabelHead(&mesh));
  return mesh;
}

absl::StatusOr<HeadMesh> LoadTemplateHead(const TemplateOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  std::string path = options.canonical_mesh_path;
  if (path.empty()) {
    ASSIGN_OR_RETURN(path, ResolveCanonicalMeshPath());
  }
  ASSIGN_OR_RETURN(CanonicalFaceMesh canonical, ReadCanonicalFaceMesh(path));
  auto mesh = BuildTemplateHead(canonical, options.skull);
  if (!mesh.ok()) return Annotate(mesh.status(), path);
  return mesh;
}

}  // namespace avatar::head

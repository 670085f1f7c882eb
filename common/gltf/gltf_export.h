// Writes the rigged avatar as binary glTF (GLB): mesh with normals/UVs, optional baseColor
// texture (PNG), the 52 ARKit morph targets (names in mesh.extras.targetNames), a skin with
// joints "head" and "jaw" (weights from the rig's M) and optional animations.
#ifndef AVATAR_COMMON_GLTF_GLTF_EXPORT_H_
#define AVATAR_COMMON_GLTF_GLTF_EXPORT_H_

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"
#include "common/rig/rig.h"

namespace avatar::gltf {

// 8-bit sRGB RGB pixels, row-major, top row first (glTF UV (0,0) is the top-left texel).
struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;  // width * height * 3
  absl::Status Validate() const;
};

// Keyframed motion: ARKit weights per key, optional rigid head pose per key. The jaw joint's
// rotation/translation is derived from the weights (jawOpen, jawLeft, ...), as in the rig.
struct AvatarAnimation {
  std::string name = "capture";
  std::vector<float> times_s;  // strictly increasing, >= 0
  Eigen::MatrixXf weights;     // 52 x times_s.size(), ARKit order; clamped to [0, 1]
  // Either empty or one per key: the head joint's pose (parent frame from head frame).
  std::vector<Eigen::Quaternionf> head_rotation;
  std::vector<Eigen::Vector3f> head_translation_m;
  absl::Status Validate() const;
};

struct GltfExportOptions {
  // Base colour when no texture is given (linear RGB, a neutral skin tone).
  Eigen::Vector3f base_color = Eigen::Vector3f(0.80f, 0.62f, 0.52f);
  float roughness = 0.7f;
  // false: morph targets hold the rig's de-skinned deltas D_i and the jaw moves only through
  // the "jaw" joint (exact S(w); animations carry the joint). true: jaw shapes' skinned
  // displacement is baked into their targets, for viewers that only drive morph weights.
  bool bake_jaw_into_morph_targets = false;
  // Also store per-target NORMAL deltas (shading follows the expression).
  bool morph_normals = true;
  std::string generator = "avatar-backend";
  absl::Status Validate() const;
};

// The GLB bytes. texture may be null.
absl::StatusOr<std::string> ExportAvatarGlb(const head::HeadMesh& mesh, const rig::Rig& rig,
                                            const RgbImage* texture,
                                            const std::vector<AvatarAnimation>& animations,
                                            const GltfExportOptions& options = {});

// Same, written to path (parent folder must exist).
absl::Status WriteAvatarGlb(const std::string& path, const head::HeadMesh& mesh,
                            const rig::Rig& rig, const RgbImage* texture,
                            const std::vector<AvatarAnimation>& animations,
                            const GltfExportOptions& options = {});

// The template head with its rig (avatarctl export-template): untextured, or with the
// segmentation colours (T_seg) as its baseColor texture.
absl::Status ExportTemplateGlb(const std::string& path, bool segmentation_texture = false);

// PNG bytes of an image (OpenImageIO).
absl::StatusOr<std::string> EncodePng(const RgbImage& image);

}  // namespace avatar::gltf

#endif  // AVATAR_COMMON_GLTF_GLTF_EXPORT_H_

// Reads back one of our avatar GLBs (for motion capture: add animations to a delivered
// avatar) and checks it carries our rig: 52 ARKit morph targets and the head/jaw skin.
#ifndef AVATAR_COMMON_GLTF_GLTF_LOAD_H_
#define AVATAR_COMMON_GLTF_GLTF_LOAD_H_

#include <string>
#include <vector>

#include <Eigen/Core>
#include <tiny_gltf.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/gltf/gltf_builder.h"
#include "common/gltf/gltf_export.h"

namespace avatar::gltf {

struct AvatarGlb {
  tinygltf::Model model;
  int mesh_node = -1;  // node with the skinned avatar mesh
  int head_node = -1;  // joint "head"
  int jaw_node = -1;   // joint "jaw"
  std::vector<std::string> target_names;  // mesh.extras.targetNames (ARKit order)
  int num_vertices = 0;
  Eigen::Matrix3Xf neutral;  // POSITION of the mesh, head frame, metres
  bool has_texture = false;
  // The encoded bytes (PNG or JPEG, as stored) of the base-colour texture's image when
  // has_texture and the image lives in a buffer view (ours always does); else empty.
  std::string texture_image;
  bool jaw_baked = false;  // mesh.extras.avatarRig.jawBaked
  internal::JawRigParams jaw;
};

// NOT_FOUND for a missing file, INVALID_ARGUMENT for a file that is not GLB,
// FAILED_PRECONDITION "not an avatar GLB: missing morph targets/jaw joint" when the rig is
// absent.
absl::StatusOr<AvatarGlb> LoadAvatarGlb(const std::string& path);
absl::StatusOr<AvatarGlb> ParseAvatarGlb(const std::string& bytes);

// Adds an animation (morph weights, jaw joint from the weights, optional head pose).
absl::Status AddAnimation(const AvatarAnimation& animation, AvatarGlb* glb);

// Serialises back to GLB bytes / a file.
absl::StatusOr<std::string> SerializeAvatarGlb(const AvatarGlb& glb);
absl::Status SaveAvatarGlb(const AvatarGlb& glb, const std::string& path);

}  // namespace avatar::gltf

#endif  // AVATAR_COMMON_GLTF_GLTF_LOAD_H_

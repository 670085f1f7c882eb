// Internal: appends typed data to a tinygltf model's single buffer (4-byte aligned views,
// accessors with min/max where glTF requires them) and writes avatar animations.
#ifndef AVATAR_COMMON_GLTF_GLTF_BUILDER_H_
#define AVATAR_COMMON_GLTF_GLTF_BUILDER_H_

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <tiny_gltf.h>

#include "absl/status/status.h"
#include "common/gltf/gltf_export.h"

namespace avatar::gltf::internal {

// Appends bytes as a new bufferView (target 0 = none) and returns its index.
int AddBufferView(tinygltf::Model* model, const void* data, size_t bytes, int target);

// Accessor over a new bufferView. type: TINYGLTF_TYPE_*, component: TINYGLTF_COMPONENT_TYPE_*.
// with_min_max computes per-component min/max (floats only).
int AddAccessor(tinygltf::Model* model, const void* data, size_t count, int component, int type,
                int target, bool with_min_max);

// Float VEC3 accessor of `count` elements stored sparsely: only elements with a non-zero
// component are written (indices + values); an all-zero array has no buffer data at all.
// min/max always included (POSITION morph targets require them).
int AddSparseVec3Accessor(tinygltf::Model* model, const float* dense, size_t count);

// Jaw parameters as stored in the GLB (mesh.extras.avatarRig) so animations can be added to a
// loaded file without the C++ rig.
struct JawRigParams {
  Eigen::Vector3f pivot_head = Eigen::Vector3f::Zero();
  std::array<Eigen::Vector3f, rig::kNumArkitShapes> euler_xyz_rad;
  std::array<Eigen::Vector3f, rig::kNumArkitShapes> translation_m;
};
JawRigParams JawParamsFromRig(const rig::Rig& rig);
tinygltf::Value JawParamsToValue(const JawRigParams& params);
absl::Status JawParamsFromValue(const tinygltf::Value& value, JawRigParams* params);

// Adds one animation driving the mesh node's morph weights and the jaw node (and the head node
// when the animation has a head pose).
absl::Status AppendAnimation(const AvatarAnimation& animation, const JawRigParams& jaw,
                             bool jaw_baked, int mesh_node, int head_node, int jaw_node,
                             tinygltf::Model* model);

}  // namespace avatar::gltf::internal

#endif  // AVATAR_COMMON_GLTF_GLTF_BUILDER_H_

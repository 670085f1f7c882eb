// The ARKit-52 face rig on the template head (METHOD.md §6): linear blendshapes with jaw
// skinning, S(w) = (M R(w) + (1 - M) I)(N + sum_i w_i D_i) + M T(w), and a rigid head pose.
#ifndef AVATAR_COMMON_RIG_RIG_H_
#define AVATAR_COMMON_RIG_RIG_H_

#include <array>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SparseCore>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"
#include "common/rig/arkit.h"

namespace avatar::rig {

// Amplitudes of the jaw-driving shapes; the other shapes' amplitudes are fixed in author.cc.
struct RigOptions {
  float jaw_open_deg = 22.0f;      // jawOpen: rotation about +X at the pivot (chin down)
  float jaw_side_deg = 5.0f;       // jawLeft/Right: rotation about Y (chin toward that side)
  float jaw_side_m = 0.004f;       // jawLeft/Right: translation along X
  float jaw_forward_m = 0.008f;    // jawForward: translation along +Z
  absl::Status Validate() const;
};

// R and T of one weight vector; the jaw moves a point as p' = R (p - pivot) + pivot + T
// (rotation about the pivot, the paper's R(w)/T(w) with the pivot folded in).
struct JawPose {
  Eigen::Matrix3f rotation = Eigen::Matrix3f::Identity();
  Eigen::Vector3f translation_m = Eigen::Vector3f::Zero();
  Eigen::Vector3f euler_xyz_rad = Eigen::Vector3f::Zero();  // R = Rz(z) Ry(y) Rx(x)
};

struct Rig {
  Eigen::Matrix3Xf neutral;  // N: the template positions, head frame, metres
  // D: 3V x 52, column i is shape i's de-skinned delta flattened (x0, y0, z0, x1, ...).
  Eigen::SparseMatrix<float> deltas;
  Eigen::VectorXf jaw_weight;    // M per vertex in [0, 1]: 0 skull, 1 jaw
  std::vector<int> jaw_vertices;  // vertices with M > 0
  Eigen::Vector3f jaw_pivot_head = Eigen::Vector3f::Zero();
  // Per-shape jaw Euler angles (x, y, z in radians) and translations (metres).
  std::array<Eigen::Vector3f, kNumArkitShapes> jaw_euler_rad;
  std::array<Eigen::Vector3f, kNumArkitShapes> jaw_translation_m;

  int num_vertices() const { return static_cast<int>(neutral.cols()); }
};

// Authors the 52 shapes procedurally from the head's vertex groups and regions.
absl::StatusOr<Rig> BuildArkitRig(const head::HeadMesh& mesh, const RigOptions& options = {});

// Weight vectors have kNumArkitShapes entries in ArkitShape order; values are clamped to
// [0, 1]. INVALID_ARGUMENT for a wrong size or a non-finite value.
absl::Status CheckWeights(const Eigen::Ref<const Eigen::MatrixXf>& weights);

// R(w), T(w): Euler-angle interpolation sum_i w_i euler_i, T = sum_i w_i T_i.
JawPose EvaluateJaw(const Rig& rig, const Eigen::Ref<const Eigen::VectorXf>& weights);

// S(w) into out (3 x V, head frame).
absl::Status EvaluateRig(const Rig& rig, const Eigen::Ref<const Eigen::VectorXf>& weights,
                         Eigen::Matrix3Xf* out);

// Batch: weights is 52 x B; out becomes 3V x B, column b = S(w_b) flattened like `deltas`
// (Eigen::Map<Eigen::Matrix3Xf>(out->col(b).data(), 3, V) views one mesh).
absl::Status EvaluateRigBatch(const Rig& rig, const Eigen::Ref<const Eigen::MatrixXf>& weights,
                              Eigen::MatrixXf* out);

// P_rigid ∘ S(w): S(w) then world_from_head (rotation about the head-frame origin + shift).
absl::Status EvaluatePosed(const Rig& rig, const Eigen::Ref<const Eigen::VectorXf>& weights,
                           const Eigen::Isometry3f& world_from_head, Eigen::Matrix3Xf* out);

// world_from_head for a head turned by pitch (about X, positive = nose down),
// yaw (about Y, positive = nose toward +X) and roll (about Z), applied as Ry * Rx * Rz.
Eigen::Isometry3f HeadPoseFromEuler(float pitch_deg, float yaw_deg, float roll_deg,
                                    const Eigen::Vector3f& translation_m = Eigen::Vector3f::Zero());

}  // namespace avatar::rig

#endif  // AVATAR_COMMON_RIG_RIG_H_

#include "common/rig/rig.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace avatar::rig {
namespace {

constexpr float kDegToRad = 3.14159265358979323846f / 180.0f;

Eigen::Matrix3f EulerXyz(const Eigen::Vector3f& e) {
  return (Eigen::AngleAxisf(e.z(), Eigen::Vector3f::UnitZ()) *
          Eigen::AngleAxisf(e.y(), Eigen::Vector3f::UnitY()) *
          Eigen::AngleAxisf(e.x(), Eigen::Vector3f::UnitX()))
      .toRotationMatrix();
}

// Applies the jaw skinning in place to one flattened mesh.
void SkinJaw(const Rig& rig, const JawPose& jaw, float* flat) {
  const Eigen::Matrix3f A = jaw.rotation - Eigen::Matrix3f::Identity();
  const Eigen::Vector3f& c = rig.jaw_pivot_head;
  for (int v : rig.jaw_vertices) {
    Eigen::Map<Eigen::Vector3f> p(flat + 3 * static_cast<size_t>(v));
    p += rig.jaw_weight[v] * (A * (p - c) + jaw.translation_m);
  }
}

}  // namespace

absl::Status RigOptions::Validate() const {
  if (!(jaw_open_deg > 0.f && jaw_open_deg <= 45.f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("RigOptions.jaw_open_deg must be in (0, 45], got ", jaw_open_deg));
  }
  if (!(jaw_side_deg >= 0.f && jaw_side_deg <= 20.f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("RigOptions.jaw_side_deg must be in [0, 20], got ", jaw_side_deg));
  }
  if (!(jaw_side_m >= 0.f && jaw_side_m <= 0.03f) || !(jaw_forward_m >= 0.f && jaw_forward_m <= 0.03f)) {
    return absl::InvalidArgumentError("RigOptions jaw translations must be in [0, 0.03] m");
  }
  return absl::OkStatus();
}

absl::Status CheckWeights(const Eigen::Ref<const Eigen::MatrixXf>& weights) {
  if (weights.rows() != kNumArkitShapes) {
    return absl::InvalidArgumentError(absl::StrCat(
        "weights must have ", kNumArkitShapes, " rows (ARKit shapes), got ", weights.rows()));
  }
  if (!weights.allFinite()) {
    return absl::InvalidArgumentError("weights contain NaN or infinity");
  }
  return absl::OkStatus();
}

JawPose EvaluateJaw(const Rig& rig, const Eigen::Ref<const Eigen::VectorXf>& weights) {
  JawPose jaw;
  for (int i = 0; i < kNumArkitShapes; ++i) {
    const float w = std::clamp(weights[i], 0.f, 1.f);
    if (w == 0.f) continue;
    jaw.euler_xyz_rad += w * rig.jaw_euler_rad[i];
    jaw.translation_m += w * rig.jaw_translation_m[i];
  }
  jaw.rotation = EulerXyz(jaw.euler_xyz_rad);
  return jaw;
}

absl::Status EvaluateRigBatch(const Rig& rig, const Eigen::Ref<const Eigen::MatrixXf>& weights,
                              Eigen::MatrixXf* out) {
  if (auto s = CheckWeights(weights); !s.ok()) return s;
  const Eigen::MatrixXf w = weights.cwiseMax(0.f).cwiseMin(1.f);
  const Eigen::Map<const Eigen::VectorXf> n(rig.neutral.data(), rig.neutral.size());
  out->resize(rig.neutral.size(), w.cols());
  // Column by column: Eigen's sparse x dense-matrix product walks the result row-wise, which
  // is several times slower than one sparse x vector product per column here.
  for (Eigen::Index b = 0; b < w.cols(); ++b) {
    out->col(b).noalias() = rig.deltas * w.col(b);
    out->col(b) += n;
    SkinJaw(rig, EvaluateJaw(rig, w.col(b)), out->col(b).data());
  }
  return absl::OkStatus();
}

absl::Status EvaluateRig(const Rig& rig, const Eigen::Ref<const Eigen::VectorXf>& weights,
                         Eigen::Matrix3Xf* out) {
  if (auto s = CheckWeights(weights); !s.ok()) return s;
  const Eigen::VectorXf w = weights.cwiseMax(0.f).cwiseMin(1.f);
  out->resize(3, rig.num_vertices());
  Eigen::Map<Eigen::VectorXf> flat(out->data(), out->size());
  flat.noalias() = rig.deltas * w;
  flat += Eigen::Map<const Eigen::VectorXf>(rig.neutral.data(), rig.neutral.size());
  SkinJaw(rig, EvaluateJaw(rig, w), out->data());
  return absl::OkStatus();
}

absl::Status EvaluatePosed(const Rig& rig, const Eigen::Ref<const Eigen::VectorXf>& weights,
                           const Eigen::Isometry3f& world_from_head, Eigen::Matrix3Xf* out) {
  if (auto s = EvaluateRig(rig, weights, out); !s.ok()) return s;
  *out = (world_from_head.linear() * *out).colwise() + world_from_head.translation();
  return absl::OkStatus();
}

Eigen::Isometry3f HeadPoseFromEuler(float pitch_deg, float yaw_deg, float roll_deg,
                                    const Eigen::Vector3f& translation_m) {
  Eigen::Isometry3f pose = Eigen::Isometry3f::Identity();
  pose.linear() = (Eigen::AngleAxisf(yaw_deg * kDegToRad, Eigen::Vector3f::UnitY()) *
                   Eigen::AngleAxisf(pitch_deg * kDegToRad, Eigen::Vector3f::UnitX()) *
                   Eigen::AngleAxisf(roll_deg * kDegToRad, Eigen::Vector3f::UnitZ()))
                      .toRotationMatrix();
  pose.translation() = translation_m;
  return pose;
}

}  // namespace avatar::rig

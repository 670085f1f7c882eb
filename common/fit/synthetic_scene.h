// Test and benchmark support (header-only, not part of avatar_fit): a known personalised
// head (the template with a smooth deformation of our own) seen by known cameras, with its
// 68 markers projected and noised, as ground truth for the rigid and shape fits.
#ifndef AVATAR_COMMON_FIT_SYNTHETIC_SCENE_H_
#define AVATAR_COMMON_FIT_SYNTHETIC_SCENE_H_

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/statusor.h"
#include "common/fit/rigid_fit.h"
#include "common/fit/shape_fit.h"
#include "common/head/landmarks68.h"
#include "common/head/template_head.h"
#include "common/render/camera.h"
#include "common/rig/rig.h"

namespace avatar::fit::testing {

constexpr double kDegToRad = M_PI / 180.0;

// The template head and its ARKit rig, built on first use and kept for the test binary (the
// fixture of the expression, calibration and reprojection tests); the error if either
// cannot be built.
struct TemplateRig {
  head::HeadMesh mesh;
  rig::Rig rig;
};
inline const absl::StatusOr<TemplateRig>& SharedTemplateRig() {
  static const auto* shared = [] {
    using Result = absl::StatusOr<TemplateRig>;
    absl::StatusOr<head::HeadMesh> m = head::LoadTemplateHead();
    if (!m.ok()) return new Result(m.status());
    absl::StatusOr<rig::Rig> r = rig::BuildArkitRig(*m);
    if (!r.ok()) return new Result(r.status());
    return new Result(TemplateRig{*std::move(m), *std::move(r)});
  }();
  return *shared;
}

// The template 8 % wider, with the nose 6 mm longer (forward, 2 mm down) and the eyes set
// 3 mm deeper, each by a Gaussian falloff: not in the span of the fit's RBF model.
inline Eigen::Matrix3Xf GroundTruthShape(const head::HeadMesh& mesh) {
  const auto markers = *head::TemplateMarkers68(mesh);
  const Eigen::Vector3d nose_tip = markers[30];
  Eigen::Vector3d eye_r = Eigen::Vector3d::Zero(), eye_l = Eigen::Vector3d::Zero();
  for (int i = 36; i < 42; ++i) eye_r += markers[i] / 6.0;
  for (int i = 42; i < 48; ++i) eye_l += markers[i] / 6.0;
  const auto gauss = [](const Eigen::Vector3d& x, const Eigen::Vector3d& c, double sigma) {
    return std::exp(-(x - c).squaredNorm() / (2 * sigma * sigma));
  };
  Eigen::Matrix3Xf out = mesh.positions;
  for (int v = 0; v < out.cols(); ++v) {
    const Eigen::Vector3d x = mesh.positions.col(v).cast<double>();
    Eigen::Vector3d y = x;
    y.x() *= 1.08;
    y += gauss(x, nose_tip, 0.015) * Eigen::Vector3d(0, -0.002, 0.006);
    y.z() -= 0.003 * (gauss(x, eye_r, 0.012) + gauss(x, eye_l, 0.012));
    out.col(v) = y.cast<float>();
  }
  return out;
}

struct SyntheticView {
  render::Camera camera;  // cam_from_world = true cam_from_head
  Landmarks68 landmarks_px;
  double yaw_deg = 0, pitch_deg = 0;
};

// cam_from_head for a head turned by yaw (about its +Y) and pitch (about its +X), `distance`
// metres in front of the camera, offset (metres) in the camera's x/y.
inline Eigen::Isometry3d CamFromHead(double yaw_deg, double pitch_deg, double roll_deg,
                                     double distance_m, const Eigen::Vector2d& offset_m) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  const Eigen::Matrix3d roll(Eigen::AngleAxisd(roll_deg * kDegToRad, Eigen::Vector3d::UnitZ()));
  pose.linear() = roll *
                  Eigen::Vector3d(1, -1, -1).asDiagonal() *
                  Eigen::AngleAxisd(yaw_deg * kDegToRad, Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(pitch_deg * kDegToRad, Eigen::Vector3d::UnitX());
  pose.translation() = Eigen::Vector3d(offset_m.x(), offset_m.y(), distance_m);
  return pose;
}

// `count` views, yaw in ±max_yaw_deg, pitch in ±15°, roll in ±5°, distance 0.45-0.9 m,
// 640x480 at 40° horizontal FOV; landmarks = PosedMarkers68 of `positions` projected, plus
// Gaussian noise of sigma noise_px. Fixed seed.
inline std::vector<SyntheticView> MakeViews(const head::HeadMesh& mesh,
                                            const Eigen::Matrix3Xf& positions, int count,
                                            double max_yaw_deg, double noise_px,
                                            unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> yaw(-max_yaw_deg, max_yaw_deg), pitch(-15, 15),
      roll(-5, 5), dist(0.45, 0.9), off(-0.03, 0.03);
  std::normal_distribution<double> noise(0.0, noise_px);
  std::vector<SyntheticView> views;
  for (int i = 0; i < count; ++i) {
    SyntheticView v;
    v.yaw_deg = yaw(rng);
    v.pitch_deg = pitch(rng);
    const double r = roll(rng), d = dist(rng);
    const Eigen::Vector2d o(off(rng), off(rng));
    v.camera =
        render::Camera::FromFov(640, 480, 40.0, CamFromHead(v.yaw_deg, v.pitch_deg, r, d, o));
    const auto markers =
        *head::PosedMarkers68(mesh, positions, v.camera.cam_from_world.linear());
    for (int l = 0; l < head::kNumLandmarks68; ++l) {
      v.landmarks_px[l] = v.camera.ProjectCam(v.camera.cam_from_world * markers[l]) +
                          Eigen::Vector2d(noise(rng), noise(rng));
    }
    views.push_back(v);
  }
  return views;
}

inline std::vector<FrameLandmarks> ToFrames(const std::vector<SyntheticView>& views) {
  std::vector<FrameLandmarks> frames;
  for (const SyntheticView& v : views) {
    FrameLandmarks f;
    f.landmarks_px = v.landmarks_px;
    f.width = v.camera.width;
    f.height = v.camera.height;
    frames.push_back(f);
  }
  return frames;
}

inline double RotationErrorDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() / kDegToRad;
}

}  // namespace avatar::fit::testing

#endif  // AVATAR_COMMON_FIT_SYNTHETIC_SCENE_H_

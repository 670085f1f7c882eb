#include "common/fit/rigid_fit.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/fit/synthetic_scene.h"
#include "common/head/template_head.h"

namespace avatar::fit {
namespace {

using ::avatar::fit::testing::GroundTruthShape;
using ::avatar::fit::testing::MakeViews;
using ::avatar::fit::testing::RotationErrorDeg;
using ::testing::HasSubstr;

// 30 views, yaw ±50°, pitch ±15°, 1 px noise, true shape, true FOV.
// Noise-limited: at 0.9 m the inter-ocular distance is ~95 px, so 1 px noise leaves pitch
// (depth of the nearly planar brow/eye/nose set) uncertain by ~1-2°.
constexpr double kMaxRotationErrorDeg = 2.5;
constexpr double kMaxMedianRotationErrorDeg = 1.0;
constexpr double kMaxDistanceErrorFraction = 0.03;  // of the true distance
constexpr double kMaxRmsPx = 1.8;  // 1 px noise per axis => ~1.4 px expected distance

class RigidFitTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    absl::StatusOr<head::HeadMesh> m = head::LoadTemplateHead();
    ASSERT_TRUE(m.ok()) << m.status();
    mesh_ = new head::HeadMesh(*std::move(m));
  }
  static const head::HeadMesh& mesh() { return *mesh_; }
  static head::HeadMesh* mesh_;
};
head::HeadMesh* RigidFitTest::mesh_ = nullptr;

TEST_F(RigidFitTest, RecoversKnownPosesOfTheTrueShape) {
  const Eigen::Matrix3Xf truth = GroundTruthShape(mesh());
  const auto views = MakeViews(mesh(), truth, 30, 50.0, 1.0, 7);
  std::vector<double> rot_err;
  double worst_dist = 0, worst_rms = 0;
  for (const auto& v : views) {
    absl::StatusOr<RigidFit> fit =
        FitRigidPose(mesh(), truth, v.landmarks_px, v.camera.width, v.camera.height);
    ASSERT_TRUE(fit.ok()) << fit.status();
    const double e = RotationErrorDeg(fit->camera.cam_from_world.linear(),
                                      v.camera.cam_from_world.linear());
    rot_err.push_back(e);
    EXPECT_LE(e, kMaxRotationErrorDeg) << "yaw " << v.yaw_deg << " pitch " << v.pitch_deg;
    const double d_true = v.camera.cam_from_world.translation().norm();
    const double d_err =
        std::abs(fit->camera.cam_from_world.translation().norm() - d_true) / d_true;
    worst_dist = std::max(worst_dist, d_err);
    worst_rms = std::max(worst_rms, fit->rms_px);
    EXPECT_NEAR(fit->rms_iod, fit->rms_px / InterOcularPx(v.landmarks_px), 1e-12);
  }
  std::sort(rot_err.begin(), rot_err.end());
  const double median = rot_err[rot_err.size() / 2];
  RecordProperty("median_rotation_error_deg", std::to_string(median));
  std::printf("rigid: rotation error median %.3f max %.3f deg; distance error max %.2f %%; "
              "rms max %.2f px\n", median, rot_err.back(), 100 * worst_dist, worst_rms);
  EXPECT_LE(median, kMaxMedianRotationErrorDeg);
  EXPECT_LE(worst_dist, kMaxDistanceErrorFraction);
  EXPECT_LE(worst_rms, kMaxRmsPx);
}

TEST_F(RigidFitTest, JawLandmarksFollowTheSilhouette) {
  // With the jaw line in the set, the sliding contour must keep the fit as good as the
  // noise at large yaw (a fixed frontal jaw would be off by many pixels).
  // Jaw points snap to vertices of their row (~3-5 mm apart), so a small pose difference
  // can move a pick by one vertex: bound the mean and the worst view separately.
  constexpr double kMaxMeanJawRmsPx = 2.5;
  constexpr double kMaxJawRmsPx = 4.5;
  const Eigen::Matrix3Xf truth = GroundTruthShape(mesh());
  const auto views = MakeViews(mesh(), truth, 30, 50.0, 1.0, 11);
  RigidFitOptions options;
  options.landmarks = AllButInnerLips();
  double sum_jaw = 0, max_rot = 0;
  for (const auto& v : views) {
    absl::StatusOr<RigidFit> fit =
        FitRigidPose(mesh(), truth, v.landmarks_px, 640, 480, options);
    ASSERT_TRUE(fit.ok()) << fit.status();
    double jaw_sq = 0;
    for (int l = 0; l < 17; ++l) jaw_sq += fit->residual_px[l].squaredNorm();
    const double jaw_rms = std::sqrt(jaw_sq / 17);
    sum_jaw += jaw_rms;
    EXPECT_LE(jaw_rms, kMaxJawRmsPx) << "yaw " << v.yaw_deg;
    const double e = RotationErrorDeg(fit->camera.cam_from_world.linear(),
                                      v.camera.cam_from_world.linear());
    max_rot = std::max(max_rot, e);
    EXPECT_LE(e, kMaxRotationErrorDeg);
  }
  std::printf("rigid, 60 points with the sliding jaw: mean jaw rms %.2f px, max rotation "
              "error %.2f deg\n", sum_jaw / views.size(), max_rot);
  EXPECT_LE(sum_jaw / views.size(), kMaxMeanJawRmsPx);
}

TEST_F(RigidFitTest, InitialPoseIsUsedAndConverges) {
  const Eigen::Matrix3Xf truth = GroundTruthShape(mesh());
  const auto views = MakeViews(mesh(), truth, 2, 30.0, 1.0, 3);
  // Start from the other view's pose: must still converge to this view's.
  absl::StatusOr<RigidFit> fit =
      FitRigidPose(mesh(), truth, views[0].landmarks_px, 640, 480, {},
                   views[1].camera.cam_from_world);
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_LE(RotationErrorDeg(fit->camera.cam_from_world.linear(),
                             views[0].camera.cam_from_world.linear()),
            kMaxRotationErrorDeg);
}

TEST_F(RigidFitTest, BadInputSaysWhat) {
  const auto views = MakeViews(mesh(), mesh().positions, 1, 0.0, 0.0, 1);
  Landmarks68 lm = views[0].landmarks_px;
  absl::StatusOr<RigidFit> fit = FitRigidPose(mesh(), mesh().positions, lm, 0, 480);
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(fit.status().message(), HasSubstr("image size must be positive"));

  lm[40].x() = std::numeric_limits<double>::quiet_NaN();
  fit = FitRigidPose(mesh(), mesh().positions, lm, 640, 480);
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(fit.status().message(), HasSubstr("landmark 40 is not finite"));

  RigidFitOptions options;
  options.landmarks = {30, 30, 31, 32, 33, 34};
  fit = FitRigidPose(mesh(), mesh().positions, views[0].landmarks_px, 640, 480, options);
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(fit.status().message(), HasSubstr("out of 0..67 or repeated"));

  fit = FitRigidPose(mesh(), Eigen::Matrix3Xf::Zero(3, 10), views[0].landmarks_px, 640, 480);
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(fit.status().message(), HasSubstr("positions have 10 vertices"));
}

}  // namespace
}  // namespace avatar::fit

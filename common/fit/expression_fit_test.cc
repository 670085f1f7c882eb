#include "common/fit/expression_fit.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/fit/synthetic_scene.h"
#include "common/fit/template_rig_test_base.h"
#include "common/head/template_head.h"
#include "common/rig/arkit.h"

namespace avatar::fit {
namespace {

using ::avatar::fit::testing::CamFromHead;
using ::avatar::fit::testing::RotationErrorDeg;
using ::testing::HasSubstr;

constexpr double kNoisePx = 0.5;
constexpr double kMaxRotationErrorDeg = 2.0;
constexpr double kMaxJawOpenError = 0.15;
constexpr double kMaxMarkerErrorM = 0.0015;  // fitted vs true S(w) markers, head frame RMS
constexpr double kMaxNeutralWeightSum = 0.5;  // neutral face: the prior keeps w near 0

class ExpressionFitTest : public fit::testing::TemplateRigTest {
 protected:
  static const head::HeadMesh& mesh() { return *mesh_; }
  static const rig::Rig& rig() { return *rig_; }
  // Landmarks of S(w) seen by camera, with noise.
  static Landmarks68 Observe(const Eigen::VectorXf& w, const render::Camera& camera,
                             unsigned seed) {
    Eigen::Matrix3Xf s;
    EXPECT_TRUE(rig::EvaluateRig(rig(), w, &s).ok());
    const auto markers = *head::PosedMarkers68(mesh(), s, camera.cam_from_world.linear());
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, kNoisePx);
    Landmarks68 lm;
    for (int l = 0; l < 68; ++l) {
      lm[l] = camera.ProjectCam(camera.cam_from_world * markers[l]) +
              Eigen::Vector2d(noise(rng), noise(rng));
    }
    return lm;
  }
  static double MarkerErrorM(const Eigen::VectorXf& a, const Eigen::VectorXf& b) {
    Eigen::Matrix3Xf sa, sb;
    EXPECT_TRUE(rig::EvaluateRig(rig(), a, &sa).ok());
    EXPECT_TRUE(rig::EvaluateRig(rig(), b, &sb).ok());
    const auto ma = *head::Markers68(sa), mb = *head::Markers68(sb);
    double s = 0;
    for (int l = 17; l < 68; ++l) s += (ma[l] - mb[l]).squaredNorm();
    return std::sqrt(s / 51);
  }
};

TEST_F(ExpressionFitTest, RecoversAnExpressionAndPose) {
  absl::StatusOr<ExpressionFitter> fitter = ExpressionFitter::Create(mesh(), rig());
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  Eigen::VectorXf truth = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  truth(rig::kJawOpen) = 0.4f;
  truth(rig::kMouthSmileLeft) = 0.5f;
  truth(rig::kMouthSmileRight) = 0.5f;
  truth(rig::kEyeBlinkLeft) = 0.7f;
  truth(rig::kBrowInnerUp) = 0.5f;
  const render::Camera camera = render::Camera::FromFov(
      640, 480, 40.0, CamFromHead(20.0, 5.0, 2.0, 0.6, Eigen::Vector2d(0.01, -0.01)));
  const Landmarks68 lm = Observe(truth, camera, 4);
  absl::StatusOr<ExpressionFit> fit = fitter->Fit(lm, 640, 480);
  ASSERT_TRUE(fit.ok()) << fit.status();
  const double rot = RotationErrorDeg(fit->pose.camera.cam_from_world.linear(),
                                      camera.cam_from_world.linear());
  const double marker_err = MarkerErrorM(fit->weights, truth);
  std::printf("expression: rotation error %.2f deg, jawOpen %.3f (true 0.4), smile %.2f/%.2f, "
              "blinkL %.2f, browInnerUp %.2f, marker error %.2f mm, rms/iod %.4f\n",
              rot, fit->weights(rig::kJawOpen), fit->weights(rig::kMouthSmileLeft),
              fit->weights(rig::kMouthSmileRight), fit->weights(rig::kEyeBlinkLeft),
              fit->weights(rig::kBrowInnerUp), 1e3 * marker_err, fit->pose.rms_iod);
  EXPECT_LE(rot, kMaxRotationErrorDeg);
  EXPECT_NEAR(fit->weights(rig::kJawOpen), truth(rig::kJawOpen), kMaxJawOpenError);
  EXPECT_LE(marker_err, kMaxMarkerErrorM);
  EXPECT_GE(fit->weights.minCoeff(), 0.f);
  EXPECT_LE(fit->weights.maxCoeff(), 1.f);
}

TEST_F(ExpressionFitTest, NeutralFaceStaysNeutral) {
  absl::StatusOr<ExpressionFitter> fitter = ExpressionFitter::Create(mesh(), rig());
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  const Eigen::VectorXf zero = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  const render::Camera camera = render::Camera::FromFov(
      640, 480, 40.0, CamFromHead(-30.0, -8.0, 0.0, 0.7, Eigen::Vector2d::Zero()));
  absl::StatusOr<ExpressionFit> fit = fitter->Fit(Observe(zero, camera, 8), 640, 480);
  ASSERT_TRUE(fit.ok()) << fit.status();
  int top = 0;
  fit->weights.maxCoeff(&top);
  std::printf("neutral: weight sum %.3f, largest %s %.3f\n", fit->weights.sum(),
              rig::ArkitShapeNames()[top], fit->weights(top));
  EXPECT_LE(fit->weights.sum(), kMaxNeutralWeightSum);
}

// A wide-open jaw with the head pitched: jaw opening and pitch/distance move the same
// landmarks. With one round, alternating pose and weights stops short of the jaw; the joint
// Gauss-Newton steps reach it.
TEST_F(ExpressionFitTest, JointPoseStepsReachAWideOpenJaw) {
  absl::StatusOr<ExpressionFitter> fitter = ExpressionFitter::Create(mesh(), rig());
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  Eigen::VectorXf truth = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  truth(rig::kJawOpen) = 0.8f;
  const render::Camera camera = render::Camera::FromFov(
      640, 480, 40.0, CamFromHead(15.0, 8.0, 0.0, 0.6, Eigen::Vector2d::Zero()));
  const Landmarks68 lm = Observe(truth, camera, 11);
  ExpressionFitOptions options;
  options.rounds = 1;
  options.joint_pose = false;
  absl::StatusOr<ExpressionFit> alternating = fitter->Fit(lm, 640, 480, options);
  ASSERT_TRUE(alternating.ok()) << alternating.status();
  options.joint_pose = true;
  absl::StatusOr<ExpressionFit> joint = fitter->Fit(lm, 640, 480, options);
  ASSERT_TRUE(joint.ok()) << joint.status();
  const double alt_err = std::abs(alternating->weights(rig::kJawOpen) - truth(rig::kJawOpen));
  const double joint_err = std::abs(joint->weights(rig::kJawOpen) - truth(rig::kJawOpen));
  std::printf("jawOpen 0.8, one round: alternating %.3f, joint %.3f\n",
              alternating->weights(rig::kJawOpen), joint->weights(rig::kJawOpen));
  EXPECT_LT(joint_err, 0.6 * alt_err);
  EXPECT_LE(joint_err, 0.12);
  EXPECT_LE(RotationErrorDeg(joint->pose.camera.cam_from_world.linear(),
                             camera.cam_from_world.linear()),
            kMaxRotationErrorDeg);
}

// The L1 prior leaves fewer shapes active on a face that shows one expression.
TEST_F(ExpressionFitTest, L1PriorKeepsTheSolveSparse) {
  absl::StatusOr<ExpressionFitter> fitter = ExpressionFitter::Create(mesh(), rig());
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  Eigen::VectorXf truth = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  truth(rig::kJawOpen) = 0.5f;
  truth(rig::kMouthSmileLeft) = 0.6f;
  const render::Camera camera = render::Camera::FromFov(
      640, 480, 40.0, CamFromHead(-10.0, 3.0, 1.0, 0.6, Eigen::Vector2d::Zero()));
  const Landmarks68 lm = Observe(truth, camera, 5);
  ExpressionFitOptions options;
  const auto off_truth_mass = [&](const Eigen::VectorXf& w) {
    double m = 0;
    for (int k = 0; k < rig::kNumArkitShapes; ++k) {
      if (k != rig::kJawOpen && k != rig::kMouthSmileLeft) m += w(k);
    }
    return m;
  };
  options.prior = 3e-3;
  options.l1_prior = 0;
  absl::StatusOr<ExpressionFit> dense = fitter->Fit(lm, 640, 480, options);
  ASSERT_TRUE(dense.ok()) << dense.status();
  options.l1_prior = 1e-2;
  absl::StatusOr<ExpressionFit> sparse = fitter->Fit(lm, 640, 480, options);
  ASSERT_TRUE(sparse.ok()) << sparse.status();
  std::printf("weight on shapes the face does not show: L1 off %.3f, on %.3f\n",
              off_truth_mass(dense->weights), off_truth_mass(sparse->weights));
  EXPECT_LT(off_truth_mass(sparse->weights), 0.8 * off_truth_mass(dense->weights));
  EXPECT_NEAR(sparse->weights(rig::kJawOpen), 0.5, kMaxJawOpenError);

  options.l1_prior = -1;
  EXPECT_EQ(fitter->Fit(lm, 640, 480, options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// jaw_open_prior replaces the L2 prior on jawOpen alone.
TEST_F(ExpressionFitTest, JawOpenPriorActsOnJawOpenAlone) {
  ExpressionFitOptions options;
  options.prior = 0.02;
  EXPECT_EQ(options.PriorPerShape(), Eigen::VectorXd::Constant(rig::kNumArkitShapes, 0.02));
  options.jaw_open_prior = 0;
  const Eigen::VectorXd p = options.PriorPerShape();
  EXPECT_EQ(p(rig::kJawOpen), 0.0);
  EXPECT_EQ(p(rig::kMouthClose), 0.02);
  EXPECT_DOUBLE_EQ(p.sum(), 0.02 * (rig::kNumArkitShapes - 1));

  absl::StatusOr<ExpressionFitter> fitter = ExpressionFitter::Create(mesh(), rig());
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  Eigen::VectorXf truth = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  truth(rig::kJawOpen) = 0.8f;
  const render::Camera camera = render::Camera::FromFov(
      640, 480, 40.0, CamFromHead(5.0, -12.0, 0.0, 0.6, Eigen::Vector2d::Zero()));
  const Landmarks68 lm = Observe(truth, camera, 3);
  absl::StatusOr<ExpressionFit> free_jaw = fitter->Fit(lm, 640, 480, options);
  options.jaw_open_prior = 5.0;  // far above the data's pull: the jaw is held shut
  absl::StatusOr<ExpressionFit> held_jaw = fitter->Fit(lm, 640, 480, options);
  ASSERT_TRUE(free_jaw.ok() && held_jaw.ok());
  std::printf("jawOpen 0.8 read with jaw_open_prior 0: %.3f, 5: %.3f\n",
              free_jaw->weights(rig::kJawOpen), held_jaw->weights(rig::kJawOpen));
  EXPECT_NEAR(free_jaw->weights(rig::kJawOpen), 0.8, kMaxJawOpenError);
  EXPECT_LT(held_jaw->weights(rig::kJawOpen), 0.5);

  options.jaw_open_prior = std::nan("");
  EXPECT_EQ(fitter->Fit(lm, 640, 480, options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(ExpressionFitTest, BadInputSaysWhat) {
  absl::StatusOr<ExpressionFitter> fitter = ExpressionFitter::Create(mesh(), rig());
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  Landmarks68 lm;
  for (auto& p : lm) p = Eigen::Vector2d(320, 240);
  lm[45] = Eigen::Vector2d(360, 240);
  lm[7].x() = std::numeric_limits<double>::quiet_NaN();
  absl::StatusOr<ExpressionFit> fit = fitter->Fit(lm, 640, 480);
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(fit.status().message(), HasSubstr("landmark 7 is not finite"));
  fit = fitter->Fit(lm, 640, 480, {}, {}, Eigen::VectorXf::Zero(3));
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);

  head::HeadMesh small;
  small.positions = Eigen::Matrix3Xf::Zero(3, 5);
  absl::StatusOr<ExpressionFitter> bad = ExpressionFitter::Create(small, rig());
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("does not match the mesh"));
}

}  // namespace
}  // namespace avatar::fit

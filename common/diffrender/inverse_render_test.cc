// Inverse rendering on synthetic targets: rendered by the same soft renderer and by the hard
// renderer (what a decoder imitates) at a known pose and expression, solved from neutral
// frontal.
#include "common/diffrender/inverse_render.h"

#include <cmath>
#include <cstdio>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "common/diffrender/test_scene.h"

namespace avatar::diffrender {
namespace {

using ::testing::HasSubstr;

constexpr double kMaxPoseErrorDeg = 2.0;   // issue #7
constexpr double kMaxJawOpenError = 0.05;  // issue #7
constexpr double kMinSmileSum = 0.2;       // truth 0.5 + 0.5
constexpr double kMaxFinalLossFraction = 0.1;

double RotationErrorDeg(const PoseParams& a, const PoseParams& b) {
  const Eigen::Matrix3d d = WorldFromHead(a).linear().transpose() * WorldFromHead(b).linear();
  return Eigen::AngleAxisd(d).angle() * 180.0 / 3.14159265358979323846;
}

class InverseRenderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto scene = testing::GetScene();
    ASSERT_TRUE(scene.ok()) << scene.status();
    scene_ = *scene;
    camera_ = testing::FaceCamera(128);
    truth_pose_ = PoseFromDegrees(-5, 20, 0);
    truth_w_ = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
    truth_w_[rig::kJawOpen] = 0.4f;
    truth_w_[rig::kMouthSmileLeft] = 0.5f;
    truth_w_[rig::kMouthSmileRight] = 0.5f;
  }

  void SolveAndCheck(const render::ImageF& target, const char* what) {
    auto solver = InverseRenderer::Create(scene_->rig, scene_->mesh, camera_);
    ASSERT_TRUE(solver.ok()) << solver.status();
    auto r = (*solver)->Solve(target, nullptr, PoseParams::Zero(), {});
    ASSERT_TRUE(r.ok()) << r.status();
    const double pose_err = RotationErrorDeg(r->pose, truth_pose_);
    const double t_err_mm = 1e3 * (r->pose.tail<3>() - truth_pose_.tail<3>()).norm();
    std::printf("%s: loss %.5f -> %.5f in %d iterations; pose error %.2f deg, translation "
                "error %.2f mm; jawOpen %.3f smileL %.3f smileR %.3f; max |weight error| %.3f\n",
                what, r->initial_loss, r->final_loss, r->iterations, pose_err, t_err_mm,
                r->weights[rig::kJawOpen], r->weights[rig::kMouthSmileLeft],
                r->weights[rig::kMouthSmileRight],
                (r->weights - truth_w_).cwiseAbs().maxCoeff());
    std::printf("  eyeBlinkLeft %.3f (truth %.2f)\n", r->weights[rig::kEyeBlinkLeft],
                truth_w_[rig::kEyeBlinkLeft]);
    EXPECT_LT(r->final_loss, kMaxFinalLossFraction * r->initial_loss);
    EXPECT_LE(pose_err, kMaxPoseErrorDeg);
    EXPECT_LE(std::abs(r->weights[rig::kJawOpen] - truth_w_[rig::kJawOpen]), kMaxJawOpenError);
    // The smile is only partly identifiable (other mouth shapes move the same corners):
    // asserted weakly, as "some smile on both sides", and reported above.
    EXPECT_GT(r->weights[rig::kMouthSmileLeft] + r->weights[rig::kMouthSmileRight], kMinSmileSum);
  }

  const testing::Scene* scene_ = nullptr;
  render::Camera camera_;
  PoseParams truth_pose_;
  Eigen::VectorXf truth_w_;

  // The target rendered by the solver's own finest-level renderer.
  void SolveSoftTarget(const char* what) {
    SoftRasterOptions ro;
    ro.sigma_px = InverseRenderOptions().levels.back().sigma_px;
    auto obj = SegObjective::Create(scene_->rig, scene_->mesh, camera_, ro);
    ASSERT_TRUE(obj.ok());
    ASSERT_TRUE((*obj)->SetTarget(render::ImageF(128, 128, 3)).ok());
    SegEvaluation ev;
    ASSERT_TRUE((*obj)->Evaluate(truth_pose_, truth_w_, false, &ev).ok());
    SolveAndCheck(ev.image, what);
  }
};

TEST_F(InverseRenderTest, RecoversSoftRenderedTarget) { SolveSoftTarget("soft target"); }

// A wider pose and mouth: pitch 8°, yaw -35°, roll 4°, jawOpen 0.7, eyeBlinkLeft 0.8.
TEST_F(InverseRenderTest, RecoversSoftRenderedTargetWidePose) {
  truth_pose_ = PoseFromDegrees(8, -35, 4);
  truth_w_[rig::kJawOpen] = 0.7f;
  truth_w_[rig::kEyeBlinkLeft] = 0.8f;
  SolveSoftTarget("soft target, wide pose");
}

TEST_F(InverseRenderTest, RecoversHardRenderedTarget) {
  auto target = testing::HardSegRender(*scene_, camera_, truth_pose_, truth_w_, 4);
  ASSERT_TRUE(target.ok()) << target.status();
  SolveAndCheck(*target, "hard target");
}

TEST_F(InverseRenderTest, CancelAndBadInput) {
  auto solver = InverseRenderer::Create(scene_->rig, scene_->mesh, camera_);
  ASSERT_TRUE(solver.ok());
  render::ImageF target(128, 128, 3);
  CancelToken cancel;
  cancel.Cancel();
  auto r = (*solver)->Solve(target, nullptr, PoseParams::Zero(), {}, &cancel);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled);

  r = (*solver)->Solve(render::ImageF(), nullptr, PoseParams::Zero(), {});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("target is empty"));
  r = (*solver)->Solve(render::ImageF(64, 128, 3), nullptr, PoseParams::Zero(), {});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("but the camera is 128x128"));
  target.data[7] = std::nanf("");
  r = (*solver)->Solve(target, nullptr, PoseParams::Zero(), {});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("non-finite"));

  InverseRenderOptions bad;
  bad.levels = {{3, 1, 0.5}};
  auto s = InverseRenderer::Create(scene_->rig, scene_->mesh, camera_, bad);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("not divisible by 3"));
}

}  // namespace
}  // namespace avatar::diffrender

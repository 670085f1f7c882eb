// Inverse rendering on synthetic targets: rendered by the same soft renderer and by the hard
// renderer (what a decoder imitates) at a known pose and expression, solved from neutral
// frontal.
#include "common/diffrender/inverse_render.h"

#include <cmath>
#include <cstdio>
#include <memory>
#include <utility>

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
  EXPECT_EQ(r->initial_render.width, target.width);
  EXPECT_EQ(r->initial_render.height, target.height);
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

  // The truth rendered by the solver's own finest-level renderer (*objective: that
  // renderer, for scoring solves against it).
  void RenderSoftTarget(render::ImageF* target,
                        std::unique_ptr<SegObjective>* objective = nullptr) {
    SoftRasterOptions ro;
    ro.sigma_px = InverseRenderOptions().levels.back().sigma_px;
    auto obj = SegObjective::Create(scene_->rig, scene_->mesh, camera_, ro);
    ASSERT_TRUE(obj.ok());
    ASSERT_TRUE((*obj)->SetTarget(render::ImageF(128, 128, 3)).ok());
    SegEvaluation ev;
    ASSERT_TRUE((*obj)->Evaluate(truth_pose_, truth_w_, false, &ev).ok());
    *target = std::move(ev.image);
    if (objective != nullptr) *objective = *std::move(obj);
  }
  void SolveSoftTarget(const char* what) {
    render::ImageF target;
    ASSERT_NO_FATAL_FAILURE(RenderSoftTarget(&target));
    SolveAndCheck(target, what);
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

// A wrong segmentation target (rendered 12° of yaw and 0.3 jawOpen away from the truth, as a
// poor deepfake swap would be) with landmarks that are right: without the anchor the solve
// follows the image away from its (true) start; with it, it stays near the landmarks.
TEST_F(InverseRenderTest, LandmarkAnchorHoldsAgainstAWrongTarget) {
  PoseParams wrong_pose = truth_pose_;
  wrong_pose[1] += 12 * 3.14159265358979323846 / 180;
  Eigen::VectorXf wrong_w = truth_w_;
  wrong_w[rig::kJawOpen] += 0.3f;
  auto target = testing::HardSegRender(*scene_, camera_, wrong_pose, wrong_w, 2);
  ASSERT_TRUE(target.ok()) << target.status();
  Eigen::Matrix3Xf shape;
  ASSERT_TRUE(rig::EvaluateRig(scene_->rig, truth_w_, &shape).ok());
  const Eigen::Isometry3d cam_from_head = camera_.cam_from_world * WorldFromHead(truth_pose_);
  LandmarkAnchor anchor;
  for (const head::SurfacePoint& sp : head::FrontalLandmarks68()) {
    Eigen::Vector3d x = Eigen::Vector3d::Zero();
    for (int j = 0; j < 3; ++j) x += sp.weight[j] * shape.col(sp.vertex[j]).cast<double>();
    anchor.markers.push_back(sp);
    anchor.target_px.push_back(camera_.ProjectCam(cam_from_head * x));
  }
  anchor.scale_px = (anchor.target_px[36] - anchor.target_px[45]).norm();
  auto solver = InverseRenderer::Create(scene_->rig, scene_->mesh, camera_);
  ASSERT_TRUE(solver.ok()) << solver.status();
  auto free = (*solver)->Solve(*target, nullptr, truth_pose_, truth_w_);
  ASSERT_TRUE(free.ok()) << free.status();
  anchor.weight = 100;
  ASSERT_TRUE((*solver)->SetLandmarkAnchor(anchor).ok());
  auto held = (*solver)->Solve(*target, nullptr, truth_pose_, truth_w_);
  ASSERT_TRUE(held.ok()) << held.status();
  const double free_err = RotationErrorDeg(free->pose, truth_pose_);
  const double held_err = RotationErrorDeg(held->pose, truth_pose_);
  std::printf("wrong target: pose error %.2f deg free, %.2f deg anchored; jawOpen %.3f / %.3f "
              "(truth %.2f); landmark loss %.2e -> %.2e\n",
              free_err, held_err, free->weights[rig::kJawOpen], held->weights[rig::kJawOpen],
              truth_w_[rig::kJawOpen], held->initial_landmark_loss, held->final_landmark_loss);
  EXPECT_EQ(free->initial_landmark_loss, 0);
  EXPECT_NEAR(held->initial_landmark_loss, 0, 1e-9);  // started at the landmarks' pose
  EXPECT_GT(free_err, 4.0);  // the image pulls the unanchored solve away
  EXPECT_LE(held_err, kMaxPoseErrorDeg);
  EXPECT_LT(std::abs(held->weights[rig::kJawOpen] - truth_w_[rig::kJawOpen]),
            std::abs(free->weights[rig::kJawOpen] - truth_w_[rig::kJawOpen]));
  // Weight 0 removes the term again.
  anchor.weight = 0;
  ASSERT_TRUE((*solver)->SetLandmarkAnchor(anchor).ok());
  auto again = (*solver)->Solve(*target, nullptr, truth_pose_, truth_w_);
  ASSERT_TRUE(again.ok());
  EXPECT_NEAR(again->final_loss, free->final_loss, 1e-6 * free->final_loss);  // 2-thread sums
  EXPECT_EQ(again->final_landmark_loss, 0);
}

// Started at the minimum of the finest level (the truth of its own soft render), the coarse
// levels (other blurs, other minima) still move the solve; keep_best returns the start, and
// the last iterate is no better.
TEST_F(InverseRenderTest, KeepBestNeverEndsAboveTheStart) {
  render::ImageF target;
  std::unique_ptr<SegObjective> obj;
  ASSERT_NO_FATAL_FAILURE(RenderSoftTarget(&target, &obj));
  InverseRenderOptions last_options;
  last_options.keep_best = false;
  auto best_solver = InverseRenderer::Create(scene_->rig, scene_->mesh, camera_);
  auto last_solver = InverseRenderer::Create(scene_->rig, scene_->mesh, camera_, last_options);
  ASSERT_TRUE(best_solver.ok() && last_solver.ok());
  auto best = (*best_solver)->Solve(target, nullptr, truth_pose_, truth_w_);
  auto last = (*last_solver)->Solve(target, nullptr, truth_pose_, truth_w_);
  ASSERT_TRUE(best.ok()) << best.status();
  ASSERT_TRUE(last.ok()) << last.status();
  std::printf("started at the minimum: loss %.3e; last iterate %.3e (iteration %d), best %.3e "
              "(iteration %d)\n",
              best->initial_loss, last->final_loss, last->best_iteration, best->final_loss,
              best->best_iteration);
  EXPECT_EQ(last->best_iteration, last->iterations + 1);
  EXPECT_GT(last->final_loss, best->initial_loss);  // the coarse levels moved it
  EXPECT_LE(best->final_loss, best->initial_loss);
  EXPECT_LE(best->final_loss, last->final_loss);
  // The returned point scores what the solve reports.
  SegEvaluation at_best;
  ASSERT_TRUE(obj->SetTarget(target).ok());
  ASSERT_TRUE(obj->Evaluate(best->pose, best->weights, false, &at_best).ok());
  EXPECT_NEAR(at_best.loss, best->final_loss, 1e-6 * std::max(best->final_loss, 1e-9));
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

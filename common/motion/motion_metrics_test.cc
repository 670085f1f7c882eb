#include "common/motion/motion_metrics.h"

#include <cmath>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/fit/synthetic_scene.h"
#include "common/fit/template_rig_test_base.h"
#include "common/head/template_head.h"
#include "common/render/camera.h"
#include "common/rig/arkit.h"

namespace avatar::motion {
namespace {

using ::testing::HasSubstr;

constexpr double kEps = 1e-9;
constexpr double kMaxExactReprojectionIod = 1e-6;   // exact landmarks: rounding only
constexpr double kMinPerturbedReprojectionIod = 0.02;  // 3 degrees of yaw moves the face
constexpr double kFovXDeg = 40.0;                    // fit::RigidFitOptions{}.fov_x_deg
constexpr int kWidth = 640, kHeight = 480;

const int kJaw = static_cast<int>(rig::ArkitShape::kJawOpen);
const int kSmile = static_cast<int>(rig::ArkitShape::kMouthSmileLeft);

Performance MakeClip(int n) {
  Performance p;
  p.fps = 25;
  for (int i = 0; i < n; ++i) {
    FrameSolve f;
    f.time_s = i / 25.0;
    f.face_found = true;
    f.pitch_deg = 0.5 * i;
    f.yaw_deg = -10 + i;
    f.roll_deg = 1;
    f.translation_m = Eigen::Vector3d(0, 0, -0.6);
    f.weights[kJaw] = 0.01f * i;
    p.frames.push_back(f);
  }
  return p;
}

TEST(CompareToTruthTest, IdenticalPerformancesHaveZeroError) {
  const Performance p = MakeClip(20);
  absl::StatusOr<TruthComparison> c = CompareToTruth(p, p);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->frames, 20);
  EXPECT_EQ(c->compared, 20);
  EXPECT_EQ(c->lost, 0);
  EXPECT_NEAR(c->pose_mae_deg, 0, kEps);
  EXPECT_NEAR(c->weights_rmse, 0, kEps);
}

TEST(CompareToTruthTest, KnownOffsetsAndLostFrames) {
  const Performance truth = MakeClip(10);
  Performance solved = truth;
  for (FrameSolve& f : solved.frames) {
    f.yaw_deg += 3;
    f.pitch_deg -= 1.5;
    f.weights[kJaw] += 0.1f;
  }
  solved.frames[4].face_found = false;  // lost
  solved.frames[7].yaw_deg += 6;        // the worst frame: (9 + 1.5) / 3
  Performance truth_gap = truth;
  truth_gap.frames[9].face_found = false;  // no face in the truth: not compared
  absl::StatusOr<TruthComparison> c = CompareToTruth(truth_gap, solved);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->compared, 8);
  EXPECT_EQ(c->lost, 1);
  EXPECT_EQ(c->spurious, 1);
  EXPECT_NEAR(c->yaw_mae_deg, (7 * 3.0 + 9.0) / 8, 1e-9);
  EXPECT_NEAR(c->pitch_mae_deg, 1.5, 1e-9);
  EXPECT_NEAR(c->roll_mae_deg, 0, 1e-9);
  EXPECT_NEAR(c->pose_mae_deg, (c->yaw_mae_deg + 1.5) / 3, 1e-9);
  EXPECT_NEAR(c->pose_max_deg, 10.5 / 3, 1e-9);
  EXPECT_NEAR(c->jaw_open_mae, 0.1, 1e-6);
  // Truth jawOpen 0.01 * i over the 8 compared frames (0-8 without 4 and 9).
  EXPECT_NEAR(c->truth_jaw_open_mean, 0.01 * (0 + 1 + 2 + 3 + 5 + 6 + 7 + 8) / 8, 1e-6);
  EXPECT_NEAR(c->weights_rmse, 0.1 / std::sqrt(52.0), 1e-6);
}

TEST(CompareToTruthTest, RejectsMismatchedClips) {
  const Performance truth = MakeClip(10);
  absl::StatusOr<TruthComparison> c = CompareToTruth(truth, MakeClip(9));
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(c.status().message(), HasSubstr("frame counts differ: truth has 10"));
  Performance shifted = truth;
  for (FrameSolve& f : shifted.frames) f.time_s += 0.03;  // 0.75 frame at 25 fps
  c = CompareToTruth(truth, shifted);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(c.status().message(), HasSubstr("more than half a frame apart"));
  Performance bad = truth;
  bad.frames[2].weights[0] = 2.f;
  c = CompareToTruth(truth, bad);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(c.status().message(), HasSubstr("solved"));
}

TEST(JitterTest, MeasuresFrameToFrameChangeOverFaceFrames) {
  Performance p = MakeClip(6);
  for (int i = 0; i < 6; ++i) {
    p.frames[i].pitch_deg = 0;
    p.frames[i].yaw_deg = i % 2 == 0 ? 1.0 : -1.0;  // +-1: |d yaw| = 2 every frame
    p.frames[i].roll_deg = 0;
    p.frames[i].weights.fill(0.f);
    p.frames[i].weights[kJaw] = i % 2 == 0 ? 0.2f : 0.f;
    p.frames[i].translation_m.x() = 0.001 * i;
  }
  p.frames[5].face_found = false;  // pairs (3,4) is the last; (4,5) is skipped
  absl::StatusOr<JitterStats> j = Jitter(p);
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(j->pairs, 4);
  EXPECT_NEAR(j->angle_change_deg, 2.0 / 3, 1e-9);
  EXPECT_NEAR(j->weights_rms_change, 0.2 / std::sqrt(52.0), 1e-6);
  EXPECT_NEAR(j->translation_change_m, 0.001, 1e-9);

  Performance still = MakeClip(1);
  j = Jitter(still);
  ASSERT_TRUE(j.ok());
  EXPECT_EQ(j->pairs, 0);
  EXPECT_EQ(j->angle_change_deg, 0);
}

// Two-pixel, one-channel images with hand-computed figures.
render::ImageF Pixels(float a, float b) {
  render::ImageF im(2, 1, 1);
  im.data = {a, b};
  return im;
}

TEST(MeasureSwapFollowingTest, ASwapThatFollowsAndOneThatIgnoresItsInput) {
  const std::vector<render::ImageF> renders = {Pixels(0, 1), Pixels(1, 0)};
  // Follows exactly: same spread, zero distance to its frame's render.
  auto follows = MeasureSwapFollowing(renders, renders);
  ASSERT_TRUE(follows.ok()) << follows.status();
  EXPECT_EQ(follows->frames, 2);
  EXPECT_DOUBLE_EQ(follows->swap_spread, 0.5);  // each pixel is 0 or 1: std 0.5
  EXPECT_DOUBLE_EQ(follows->render_spread, 0.5);
  EXPECT_DOUBLE_EQ(follows->swap_to_render_mse, 0.0);
  EXPECT_DOUBLE_EQ(follows->swap_to_mean_swap_mse, 0.25);
  // The same image whatever the frame: no spread, on the mean, far from each render.
  auto ignores = MeasureSwapFollowing({Pixels(0.5f, 0.5f), Pixels(0.5f, 0.5f)}, renders);
  ASSERT_TRUE(ignores.ok());
  EXPECT_DOUBLE_EQ(ignores->swap_spread, 0.0);
  EXPECT_DOUBLE_EQ(ignores->render_spread, 0.5);
  EXPECT_DOUBLE_EQ(ignores->swap_to_render_mse, 0.25);
  EXPECT_DOUBLE_EQ(ignores->swap_to_mean_swap_mse, 0.0);
}

TEST(MeasureSwapFollowingTest, RejectsMismatchedInput) {
  EXPECT_EQ(MeasureSwapFollowing({}, {}).status().code(), absl::StatusCode::kInvalidArgument);
  auto counts = MeasureSwapFollowing({Pixels(0, 0)}, {Pixels(0, 0), Pixels(1, 1)});
  EXPECT_EQ(counts.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(counts.status().message(), ::testing::HasSubstr("1 swaps and 2 renders"));
  auto sizes = MeasureSwapFollowing({Pixels(0, 0), render::ImageF(3, 1, 1)},
                                    {Pixels(0, 0), Pixels(1, 1)});
  EXPECT_EQ(sizes.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(sizes.status().message(), ::testing::HasSubstr("frame 1 is 3x1x1"));
}

TEST(CamFromHeadOfPoseTest, MatchesTheRigPoseSeenByAFrontalCamera) {
  FrameSolve f;
  f.pitch_deg = 8;
  f.yaw_deg = -25;
  f.roll_deg = 3;
  f.translation_m = Eigen::Vector3d(0.02, -0.01, -0.6);
  const Eigen::Isometry3f parent_from_head =
      rig::HeadPoseFromEuler(8, -25, 3, f.translation_m.cast<float>());
  const Eigen::Isometry3d cam = CamFromHeadOfPose(f);
  const Eigen::Vector3d p(0.03, 0.05, 0.09);  // a point on the face, head frame
  const Eigen::Vector3d expected =
      Eigen::Vector3d(1, -1, -1).asDiagonal() * (parent_from_head.cast<double>() * p);
  EXPECT_LT((cam * p - expected).norm(), 1e-6);
  EXPECT_GT((cam * p).z(), 0.4);  // in front of the camera
}

class LandmarkReprojectionTest : public fit::testing::TemplateRigTest {
 protected:
  static FrameSolve TruePose() {
    FrameSolve f;
    f.face_found = true;
    f.pitch_deg = 6;
    f.yaw_deg = 22;
    f.roll_deg = -3;
    f.translation_m = Eigen::Vector3d(0.01, 0.005, -0.6);
    f.weights[kJaw] = 0.4f;
    f.weights[kSmile] = 0.3f;
    return f;
  }
  // Landmarks of the posed rig projected exactly (head library's marker definition, the
  // camera built from the rig's own Euler pose), plus optional pixel noise.
  static fit::Landmarks68 Project(const FrameSolve& f, double noise_px, unsigned seed) {
    Eigen::VectorXf w(kNumWeights);
    for (int i = 0; i < kNumWeights; ++i) w[i] = f.weights[i];
    Eigen::Matrix3Xf s;
    EXPECT_TRUE(rig::EvaluateRig(*rig_, w, &s).ok());
    Eigen::Isometry3d cam_from_head = Eigen::Isometry3d::Identity();
    cam_from_head.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
    cam_from_head = cam_from_head *
                    rig::HeadPoseFromEuler(f.pitch_deg, f.yaw_deg, f.roll_deg,
                                           f.translation_m.cast<float>())
                        .cast<double>();
    const render::Camera cam = render::Camera::FromFov(kWidth, kHeight, kFovXDeg, cam_from_head);
    const auto markers = *head::PosedMarkers68(*mesh_, s, cam_from_head.linear());
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 1.0);
    fit::Landmarks68 lm;
    for (int l = 0; l < 68; ++l) {
      lm[l] = cam.ProjectCam(cam.cam_from_world * markers[l]) +
              noise_px * Eigen::Vector2d(noise(rng), noise(rng));
    }
    return lm;
  }
};

TEST_F(LandmarkReprojectionTest, ExactLandmarksReprojectToZeroAndPerturbedPosesDoNot) {
  const FrameSolve truth = TruePose();
  const fit::Landmarks68 lm = Project(truth, 0, 1);
  absl::StatusOr<LandmarkReprojectionResult> r =
      LandmarkReprojection(*mesh_, *rig_, truth, kWidth, kHeight, kFovXDeg, lm);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_LT(r->rms_iod, kMaxExactReprojectionIod);

  absl::StatusOr<LandmarkReprojector> rep = LandmarkReprojector::Create(*mesh_, *rig_);
  ASSERT_TRUE(rep.ok()) << rep.status();
  FrameSolve turned = truth;
  turned.yaw_deg += 3;
  r = rep->Evaluate(turned, kWidth, kHeight, kFovXDeg, lm);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GT(r->rms_iod, kMinPerturbedReprojectionIod);
  FrameSolve closed = truth;
  closed.weights[kJaw] = 0;  // the mouth shut: only the lower face moves
  absl::StatusOr<LandmarkReprojectionResult> all = rep->Evaluate(closed, kWidth, kHeight, kFovXDeg, lm);
  absl::StatusOr<LandmarkReprojectionResult> eyes =
      rep->Evaluate(closed, kWidth, kHeight, kFovXDeg, lm, {36, 39, 42, 45});
  ASSERT_TRUE(all.ok() && eyes.ok());
  EXPECT_GT(all->rms_iod, 5 * eyes->rms_iod);
  EXPECT_NEAR(all->rms_iod, all->rms_px / fit::InterOcularPx(lm), 1e-12);
}

TEST_F(LandmarkReprojectionTest, CalibratedMarkersMoveWithTheCalibration) {
  const FrameSolve truth = TruePose();
  const fit::Landmarks68 lm = Project(truth, 0, 1);
  absl::StatusOr<LandmarkReprojector> rep = LandmarkReprojector::Create(*mesh_, *rig_);
  ASSERT_TRUE(rep.ok()) << rep.status();
  fit::MarkerCalibration c;
  c.constant[57] = Eigen::Vector3d(0, 0.004, 0);      // 4 mm
  c.per_jaw_open[57] = Eigen::Vector3d(0, 0.005, 0);  // + 2 mm at this frame's jawOpen 0.4
  auto plain = rep->Evaluate(truth, kWidth, kHeight, kFovXDeg, lm);
  auto moved = rep->Evaluate(truth, kWidth, kHeight, kFovXDeg, lm, fit::AllLandmarks(), &c);
  ASSERT_TRUE(plain.ok() && moved.ok());
  // Only landmark 57 moves, by ~6 mm seen from 0.6 m: a few pixels at this focal length.
  EXPECT_LT(plain->residual_px[57].norm(), 0.05);
  EXPECT_GT(moved->residual_px[57].norm(), 3.0);
  EXPECT_NEAR(moved->residual_px[30].norm(), plain->residual_px[30].norm(), 1e-9);
  EXPECT_GT(moved->rms_iod, plain->rms_iod);
}

TEST_F(LandmarkReprojectionTest, PixelNoiseShowsUpAsItsRms) {
  constexpr double kNoisePx = 1.0;  // per coordinate: RMS distance sqrt(2) px
  const FrameSolve truth = TruePose();
  absl::StatusOr<LandmarkReprojectionResult> r = LandmarkReprojection(
      *mesh_, *rig_, truth, kWidth, kHeight, kFovXDeg, Project(truth, kNoisePx, 3));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_NEAR(r->rms_px, std::sqrt(2.0) * kNoisePx, 0.3);
}

TEST_F(LandmarkReprojectionTest, RejectsBadInput) {
  absl::StatusOr<LandmarkReprojector> rep = LandmarkReprojector::Create(*mesh_, *rig_);
  ASSERT_TRUE(rep.ok());
  const FrameSolve truth = TruePose();
  const fit::Landmarks68 lm = Project(truth, 0, 1);
  FrameSolve lost = truth;
  lost.face_found = false;
  auto r = rep->Evaluate(lost, kWidth, kHeight, kFovXDeg, lm);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("no face"));
  r = rep->Evaluate(truth, kWidth, kHeight, kFovXDeg, lm, {3, 68});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("landmark index 68"));
  r = rep->Evaluate(truth, 0, kHeight, kFovXDeg, lm);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("image size must be positive"));
  FrameSolve behind = truth;
  behind.translation_m.z() = 0.6;  // head behind the camera
  r = rep->Evaluate(behind, kWidth, kHeight, kFovXDeg, lm);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("behind the camera"));
  rig::Rig wrong = *rig_;
  wrong.neutral.conservativeResize(3, 10);
  auto bad = LandmarkReprojector::Create(*mesh_, wrong);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("vertices"));
}

}  // namespace
}  // namespace avatar::motion

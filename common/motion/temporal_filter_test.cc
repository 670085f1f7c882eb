#include "common/motion/temporal_filter.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/rig/arkit.h"

namespace avatar::motion {
namespace {

constexpr double kFps = 25;
constexpr int kFrames = 1000;  // 40 s: long enough for a stable RMS estimate
// Default options (sigma 1 frame) on white noise: a Gaussian of sigma s frames divides the
// noise RMS by sqrt(2 sqrt(pi) s) = 1.88; the clean curves (0.3 Hz) lose < 0.3 % of their
// amplitude. Measured 1.84-1.93 over the 5 seeds; asserted with margin:
constexpr double kMinPoseNoiseReduction = 1.7;
constexpr double kMinWeightNoiseReduction = 1.7;
// A 0 -> 0.8 jawOpen step: frames further than this from the step keep within
// kStepTolerance of their value (10 % of the step).
constexpr int kMaxStepSmearFrames = 1;
constexpr double kStepTolerance = 0.08;

const int kJaw = static_cast<int>(rig::ArkitShape::kJawOpen);

double CleanYaw(int i) { return 20.0 * std::sin(2 * M_PI * 0.3 * i / kFps); }
double CleanJaw(int i) { return 0.5 + 0.3 * std::sin(2 * M_PI * 0.3 * i / kFps + 1.0); }

Performance NoisyClip(uint64_t seed, double yaw_noise_deg, double jaw_noise) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, 1);
  Performance p;
  p.fps = kFps;
  for (int i = 0; i < kFrames; ++i) {
    FrameSolve f;
    f.time_s = i / kFps;
    f.face_found = true;
    f.yaw_deg = CleanYaw(i) + yaw_noise_deg * n(rng);
    f.translation_m = Eigen::Vector3d(0, 0, -0.6);
    f.weights[kJaw] = static_cast<float>(std::clamp(CleanJaw(i) + jaw_noise * n(rng), 0.0, 1.0));
    p.frames.push_back(f);
  }
  return p;
}

TEST(TemporalFilterTest, ReducesNoiseOnASmoothCurve) {
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    Performance p = NoisyClip(seed, 1.0, 0.03);
    double yaw_before = 0, jaw_before = 0;
    for (int i = 0; i < kFrames; ++i) {
      yaw_before += std::pow(p.frames[i].yaw_deg - CleanYaw(i), 2);
      jaw_before += std::pow(p.frames[i].weights[kJaw] - CleanJaw(i), 2);
    }
    ASSERT_TRUE(SmoothPerformance(&p).ok());
    double yaw_after = 0, jaw_after = 0;
    for (int i = 0; i < kFrames; ++i) {
      yaw_after += std::pow(p.frames[i].yaw_deg - CleanYaw(i), 2);
      jaw_after += std::pow(p.frames[i].weights[kJaw] - CleanJaw(i), 2);
      EXPECT_NEAR(p.frames[i].time_s, i / kFps, 1e-12);
    }
    const double yaw_factor = std::sqrt(yaw_before / yaw_after);
    const double jaw_factor = std::sqrt(jaw_before / jaw_after);
    EXPECT_GE(yaw_factor, kMinPoseNoiseReduction) << "seed " << seed;
    EXPECT_GE(jaw_factor, kMinWeightNoiseReduction) << "seed " << seed;
    std::cout << "seed " << seed << ": RMS error to the clean curve / " << yaw_factor
              << " (yaw), / " << jaw_factor << " (jawOpen)\n";
  }
}

TEST(TemporalFilterTest, StepIsNotSmearedAndDoesNotOvershoot) {
  Performance p;
  p.fps = kFps;
  constexpr int kStep = 50;
  for (int i = 0; i < 100; ++i) {
    FrameSolve f;
    f.time_s = i / kFps;
    f.face_found = true;
    f.weights[kJaw] = i < kStep ? 0.f : 0.8f;
    p.frames.push_back(f);
  }
  ASSERT_TRUE(SmoothPerformance(&p).ok());
  for (int i = 0; i < 100; ++i) {
    const double w = p.frames[i].weights[kJaw];
    EXPECT_GE(w, 0.0) << i;
    EXPECT_LE(w, 0.8 + 1e-6) << i;
    const int distance = i < kStep ? kStep - 1 - i : i - kStep;  // 0 = next to the step
    if (distance >= kMaxStepSmearFrames) {
      EXPECT_NEAR(w, i < kStep ? 0.0 : 0.8, kStepTolerance) << "frame " << i;
    }
  }
  // The step is still there: the frames beside it moved less than halfway.
  EXPECT_LT(p.frames[kStep - 1].weights[kJaw], 0.4);
  EXPECT_GT(p.frames[kStep].weights[kJaw], 0.4);
}

TEST(TemporalFilterTest, LostFramesUntouchedAndRunsIndependent) {
  Performance p;
  p.fps = kFps;
  for (int i = 0; i < 30; ++i) {
    FrameSolve f;
    f.time_s = i / kFps;
    f.face_found = !(i >= 10 && i < 13);
    // Run 1 (0-9) at yaw 10, run 2 (13-29) at yaw -20: any smoothing across the gap would
    // pull the run ends toward each other.
    f.yaw_deg = f.face_found ? (i < 10 ? 10 : -20) : 77;
    f.weights[kJaw] = f.face_found ? (i < 10 ? 0.2f : 0.9f) : 0.5f;
    p.frames.push_back(f);
  }
  ASSERT_TRUE(SmoothPerformance(&p).ok());
  for (int i = 0; i < 30; ++i) {
    const FrameSolve& f = p.frames[i];
    if (i >= 10 && i < 13) {
      EXPECT_FALSE(f.face_found);
      EXPECT_EQ(f.yaw_deg, 77);
      EXPECT_EQ(f.weights[kJaw], 0.5f);
    } else {
      EXPECT_TRUE(f.face_found);
      EXPECT_NEAR(f.yaw_deg, i < 10 ? 10 : -20, 1e-9) << i;
      EXPECT_NEAR(f.weights[kJaw], i < 10 ? 0.2f : 0.9f, 1e-6) << i;
    }
  }
}

TEST(TemporalFilterTest, AnglesAcrossTheWrapAreSmoothedContinuously) {
  Performance p;
  p.fps = kFps;
  for (int i = 0; i < 20; ++i) {
    FrameSolve f;
    f.time_s = i / kFps;
    f.face_found = true;
    f.roll_deg = i % 2 == 0 ? 179.0 : -179.0;  // jitter of +-1 degree about 180
    p.frames.push_back(f);
  }
  ASSERT_TRUE(SmoothPerformance(&p).ok());
  for (int i = 2; i < 18; ++i) {
    // Near +-180, not pulled toward 0 as a naive average would.
    EXPECT_GT(std::abs(p.frames[i].roll_deg), 179.0) << i;
  }
}

TEST(TemporalFilterTest, GaussianSmoothKeepsConstantsAndLines) {
  const std::vector<double> c(9, 3.5);
  for (double v : GaussianSmooth(c, 2.0)) EXPECT_NEAR(v, 3.5, 1e-12);
  std::vector<double> line;
  for (int i = 0; i < 30; ++i) line.push_back(0.1 * i);
  const std::vector<double> y = GaussianSmooth(line, 1.0);
  // Symmetric kernel inside, local lines at the ends: a line is unchanged everywhere (zero
  // phase, no lag, not even at the run ends).
  for (int i = 0; i < 30; ++i) EXPECT_NEAR(y[i], line[i], 1e-12) << i;
}

TEST(TemporalFilterTest, RejectsBadOptions) {
  Performance p = NoisyClip(1, 0, 0);
  TemporalFilterOptions o;
  o.pose_sigma_frames = -0.1;
  absl::Status st = SmoothPerformance(&p, o);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), testing::HasSubstr("pose_sigma_frames must be in [0, 100]"));
  o = TemporalFilterOptions::Uniform(101);
  st = o.Validate();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), testing::HasSubstr("pose_sigma_frames"));
  o = {};
  o.truncate_sigmas = 0.5;
  st = o.Validate();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), testing::HasSubstr("truncate_sigmas"));
  p.frames[3].time_s = p.frames[2].time_s;  // not increasing
  st = SmoothPerformance(&p);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace avatar::motion

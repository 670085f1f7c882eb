#include "common/fit/marker_calibration.h"

#include <cmath>
#include <cstdio>
#include <string>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/fit/expression_fit.h"
#include "common/fit/synthetic_scene.h"
#include "common/fit/template_rig_test_base.h"
#include "common/head/template_head.h"
#include "common/rig/arkit.h"

namespace avatar::fit {
namespace {

using ::avatar::fit::testing::CamFromHead;
using ::testing::HasSubstr;

constexpr double kNoisePx = 0.5;
constexpr double kMaxOffsetErrorM = 0.0006;  // recovered vs true offset, per landmark
constexpr double kMaxCalibratedJawError = 0.08;

class MarkerCalibrationTest : public fit::testing::TemplateRigTest {
 protected:
  static void SetUpTestSuite() {
    TemplateRigTest::SetUpTestSuite();
    if (HasFatalFailure()) return;
    absl::StatusOr<RigidFitContext> c = RigidFitContext::Create(*mesh_);
    ASSERT_TRUE(c.ok()) << c.status();
    context_ = new RigidFitContext(*std::move(c));
  }

  // A "detector" that disagrees with the markers the way dlib does with the rig: the lower
  // lip sits higher, more so with the jaw open; a cheek point of the jaw line sits higher.
  static MarkerCalibration DetectorDisagreement() {
    MarkerCalibration c;
    for (int k : {55, 56, 57, 58, 59, 65, 66, 67}) {
      c.constant[k] = Eigen::Vector3d(0, 0.002, 0);
      c.per_jaw_open[k] = Eigen::Vector3d(0, 0.005, 0.001);
    }
    c.constant[3] = Eigen::Vector3d(0.001, 0.004, 0);
    c.constant[13] = Eigen::Vector3d(-0.001, 0.004, 0);
    return c;
  }

  // A render with known pose and jawOpen: markers picked as the fitters do, moved by
  // `disagreement`, projected, plus pixel noise.
  // `noisy_px` > 0: the lower lip (55-59, 65-67) and the jaw line's cheeks (2-6, 10-14) get
  // that much pixel noise instead (a detector whose points differ in precision).
  static MarkerCalibrationSample Sample(double yaw, double pitch, float jaw_open,
                                        const MarkerCalibration& disagreement, unsigned seed,
                                        double noisy_px = 0) {
    MarkerCalibrationSample s;
    s.camera = render::Camera::FromFov(640, 480, 40.0,
                                       CamFromHead(yaw, pitch, 0.0, 0.6, Eigen::Vector2d::Zero()));
    Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
    w(rig::kJawOpen) = jaw_open;
    EXPECT_TRUE(rig::EvaluateRig(*rig_, w, &s.positions).ok());
    s.jaw_open = jaw_open;
    const auto markers = PickMarkers(context_->jaw_rows, s.positions, s.camera);
    const MarkerOffsets68 off = disagreement.OffsetsAt(jaw_open);
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 1.0);
    for (int k = 0; k < head::kNumLandmarks68; ++k) {
      const Eigen::Vector3d x =
          s.camera.cam_from_world * (head::EvalSurfacePoint(s.positions, markers[k]) + off[k]);
      const double sigma = noisy_px > 0 && IsNoisy(k) ? noisy_px : kNoisePx;
      s.detected_px[k] = s.camera.ProjectCam(x) + sigma * Eigen::Vector2d(noise(rng), noise(rng));
    }
    return s;
  }
  static bool IsNoisy(int k) {
    return (k >= 55 && k <= 59) || (k >= 65 && k <= 67) || (k >= 2 && k <= 6) ||
           (k >= 10 && k <= 14);
  }

  static std::vector<MarkerCalibrationSample> Samples(int n, const MarkerCalibration& d,
                                                      double noisy_px = 0) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> yaw(-35, 35), pitch(-10, 10), unit(0, 1);
    std::vector<MarkerCalibrationSample> out;
    for (int i = 0; i < n; ++i) {
      const float jaw = unit(rng) < 0.5 ? 0.f : static_cast<float>(unit(rng));
      out.push_back(Sample(yaw(rng), pitch(rng), jaw, d, 100 + i, noisy_px));
    }
    return out;
  }

  static RigidFitContext* context_;
};

RigidFitContext* MarkerCalibrationTest::context_ = nullptr;

TEST_F(MarkerCalibrationTest, RecoversTheDetectorsOffsets) {
  const MarkerCalibration truth = DetectorDisagreement();
  MarkerCalibrationOptions o;
  o.ridge = 0.01;
  MarkerCalibrationReport rep;
  absl::StatusOr<MarkerCalibration> c = CalibrateMarkers(*context_, Samples(80, truth), o, &rep);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(rep.samples_used, 80);
  // The lips and cheek points move by their offsets; depth (z) is seen only through yaw.
  for (int k : {3, 13, 55, 57, 59, 66}) {
    EXPECT_LT((c->constant[k] - truth.constant[k]).head<2>().norm(), kMaxOffsetErrorM) << k;
    EXPECT_LT((c->per_jaw_open[k] - truth.per_jaw_open[k]).head<2>().norm(), 2 * kMaxOffsetErrorM)
        << k;
  }
  // Points the detector agrees on stay put.
  for (int k : {30, 36, 45, 51}) EXPECT_LT(c->constant[k].norm(), kMaxOffsetErrorM) << k;
  EXPECT_GT(rep.rms_iod_before, 2 * rep.rms_iod_after);
}

TEST_F(MarkerCalibrationTest, CalibratedFitReadsTheJawTheDetectorSaw) {
  const MarkerCalibration truth = DetectorDisagreement();
  absl::StatusOr<MarkerCalibration> c = CalibrateMarkers(*context_, Samples(80, truth));
  ASSERT_TRUE(c.ok()) << c.status();
  absl::StatusOr<ExpressionFitter> fitter = ExpressionFitter::Create(*mesh_, *rig_);
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  ExpressionFitOptions plain, calibrated;
  calibrated.calibration = *c;
  double err_plain = 0, err_calibrated = 0;
  int n = 0;
  for (float jaw : {0.f, 0.4f, 0.8f}) {
    for (double yaw : {-20.0, 0.0, 25.0}) {
      const MarkerCalibrationSample s = Sample(yaw, 3.0, jaw, truth, 900 + n);
      auto a = fitter->Fit(s.detected_px, 640, 480, plain);
      auto b = fitter->Fit(s.detected_px, 640, 480, calibrated);
      ASSERT_TRUE(a.ok() && b.ok());
      err_plain += std::abs(a->weights(rig::kJawOpen) - jaw);
      err_calibrated += std::abs(b->weights(rig::kJawOpen) - jaw);
      ++n;
    }
  }
  // Measured: plain 0.124, calibrated 0.064, and 0.047 for landmarks without any
  // disagreement (the fitter's own floor: the prior and the other mouth shapes take a share
  // of a wide-open jaw).
  EXPECT_LT(err_calibrated / n, kMaxCalibratedJawError);
  EXPECT_LT(err_calibrated, 0.6 * err_plain);
}

// The calibration also measures each landmark's noise; weighting the fit by it reads the jaw
// better than weighting every point alike when some points are much noisier than others.
TEST_F(MarkerCalibrationTest, LearnsTheDetectorsNoiseAndTheFitUsesIt) {
  constexpr double kNoisyPx = 4.0;
  absl::StatusOr<MarkerCalibration> c =
      CalibrateMarkers(*context_, Samples(80, MarkerCalibration(), kNoisyPx));
  ASSERT_TRUE(c.ok()) << c.status();
  double noisy = 0, quiet = 0;
  int nn = 0, nq = 0;
  for (int k = 0; k < head::kNumLandmarks68; ++k) {
    (IsNoisy(k) ? noisy : quiet) += c->noise_iod[k];
    ++(IsNoisy(k) ? nn : nq);
  }
  noisy /= nn;
  quiet /= nq;
  std::printf("noise model: noisy points %.4f IOD, the others %.4f (pixel sigma ratio 8)\n",
              noisy, quiet);
  EXPECT_GT(noisy, 4 * quiet);
  const LandmarkWeights68 w = c->LandmarkWeights();
  EXPECT_LT(w[57], w[36]);
  EXPECT_LT(w[4], w[30]);

  absl::StatusOr<ExpressionFitter> fitter = ExpressionFitter::Create(*mesh_, *rig_);
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  ExpressionFitOptions equal, weighted;
  equal.calibration = weighted.calibration = *c;
  equal.weight_by_detector_noise = false;
  double err_equal = 0, err_weighted = 0, rot_equal = 0, rot_weighted = 0;
  int n = 0;
  for (float jaw : {0.f, 0.3f, 0.6f}) {
    for (double yaw : {-20.0, 5.0, 25.0}) {
      const MarkerCalibrationSample s = Sample(yaw, 3.0, jaw, MarkerCalibration(), 700 + n, kNoisyPx);
      auto a = fitter->Fit(s.detected_px, 640, 480, equal);
      auto b = fitter->Fit(s.detected_px, 640, 480, weighted);
      ASSERT_TRUE(a.ok() && b.ok());
      err_equal += std::abs(a->weights(rig::kJawOpen) - jaw);
      err_weighted += std::abs(b->weights(rig::kJawOpen) - jaw);
      rot_equal += testing::RotationErrorDeg(a->pose.camera.cam_from_world.linear(),
                                             s.camera.cam_from_world.linear());
      rot_weighted += testing::RotationErrorDeg(b->pose.camera.cam_from_world.linear(),
                                                s.camera.cam_from_world.linear());
      ++n;
    }
  }
  std::printf("jawOpen MAE: equal weights %.3f, noise-weighted %.3f; rotation %.2f / %.2f deg\n",
              err_equal / n, err_weighted / n, rot_equal / n, rot_weighted / n);
  EXPECT_LT(err_weighted, err_equal);
  EXPECT_LT(rot_weighted, rot_equal);
}

TEST_F(MarkerCalibrationTest, DropsDetectorFailures) {
  std::vector<MarkerCalibrationSample> s = Samples(20, MarkerCalibration());
  for (auto& p : s[4].detected_px) p += Eigen::Vector2d(60, -40);  // a face elsewhere
  MarkerCalibrationReport rep;
  ASSERT_TRUE(CalibrateMarkers(*context_, s, {}, &rep).ok());
  EXPECT_EQ(rep.samples, 20);
  EXPECT_EQ(rep.samples_used, 19);
}

TEST_F(MarkerCalibrationTest, BadInput) {
  auto few = CalibrateMarkers(*context_, Samples(5, MarkerCalibration()));
  EXPECT_EQ(few.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(few.status().message(), HasSubstr("got 5 of 5"));
  std::vector<MarkerCalibrationSample> s = Samples(12, MarkerCalibration());
  s[2].detected_px[10].x() = std::nan("");
  EXPECT_EQ(CalibrateMarkers(*context_, s).status().code(), absl::StatusCode::kInvalidArgument);
  MarkerCalibrationOptions o;
  o.iterations = 0;
  EXPECT_EQ(CalibrateMarkers(*context_, Samples(12, MarkerCalibration()), o).status().code(),
            absl::StatusCode::kInvalidArgument);
  // A fitter offset of a different point of the face is refused.
  RigidFitOptions r;
  r.marker_offsets[8] = Eigen::Vector3d(0, 0.06, 0);
  EXPECT_THAT(r.Validate().message(), HasSubstr("at most 5 cm"));
}

TEST(MarkerCalibrationText, RoundTripsAndRejectsBadTables) {
  MarkerCalibration c;
  c.constant[57] = Eigen::Vector3d(0.0001, 0.002, -0.0005);
  c.per_jaw_open[57] = Eigen::Vector3d(0, 0.004, 0.001);
  c.constant[3] = Eigen::Vector3d(1e-3 / 3, -2e-3 / 7, 1.23456789012345e-9);
  EXPECT_FALSE(c.IsZero());
  absl::StatusOr<MarkerCalibration> back = MarkerCalibration::FromText("# comment\n" + c.ToText());
  ASSERT_TRUE(back.ok()) << back.status();
  // Bit for bit, not to some decimals.
  EXPECT_EQ(back->constant[57], c.constant[57]);
  EXPECT_EQ(back->per_jaw_open[57], c.per_jaw_open[57]);
  EXPECT_EQ(back->constant[3], c.constant[3]);
  EXPECT_TRUE(MarkerCalibration().IsZero());
  EXPECT_TRUE(back->OffsetsAt(0.5)[57].isApprox(c.constant[57] + 0.5 * c.per_jaw_open[57]));

  std::string text = c.ToText();
  const std::string missing = text.substr(text.find('\n') + 1);  // no line for landmark 0
  EXPECT_THAT(MarkerCalibration::FromText(missing).status().message(),
              HasSubstr("no line for landmark 0"));
  EXPECT_THAT(MarkerCalibration::FromText(text + "5 0 0 0 0 0 0\n").status().message(),
              HasSubstr("once"));
  EXPECT_EQ(MarkerCalibration::FromText("0 a b c d e f\n").status().code(),
            absl::StatusCode::kInvalidArgument);

  // The noise column: round trip, the older 7-field tables (noise unknown: equal weights),
  // and no negative noise.
  for (int k = 0; k < head::kNumLandmarks68; ++k) c.noise_iod[k] = 0.01 + 0.001 * k;
  back = MarkerCalibration::FromText(c.ToText());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->noise_iod, c.noise_iod);
  EXPECT_GT(back->LandmarkWeights()[0], back->LandmarkWeights()[67]);
  std::string legacy;
  for (int k = 0; k < head::kNumLandmarks68; ++k) legacy += std::to_string(k) + " 0 0 0 0 0 0\n";
  back = MarkerCalibration::FromText(legacy);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(back->IsZero());
  for (double w : back->LandmarkWeights()) EXPECT_EQ(w, 1.0);
  std::string negative = legacy;
  negative.replace(negative.find("0 0 0 0 0 0 0\n"), 14, "0 0 0 0 0 0 0 -0.1\n");
  EXPECT_THAT(MarkerCalibration::FromText(negative).status().message(), HasSubstr("s >= 0"));
  RigidFitOptions r;
  r.landmark_weight[5] = 0;
  EXPECT_THAT(r.Validate().message(), HasSubstr("landmark_weight"));
}

}  // namespace
}  // namespace avatar::fit

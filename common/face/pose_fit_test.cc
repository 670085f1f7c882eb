// f_pose / features / crop math on synthetic ground truth: the template's markers projected
// at known poses (weak perspective and pinhole) with 1 px noise.
#include "common/face/pose_fit.h"

#include <cmath>
#include <limits>
#include <random>

#include "common/face/aligned_crop.h"
#include "common/face/features.h"
#include "Eigen/Geometry"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgproc.hpp"

namespace avatar::face {
namespace {

constexpr double kMaxMeanPoseErrorDeg = 2.0;      // issue #3 check, |yaw| <= 45
constexpr double kMaxMeanPoseErrorWideDeg = 4.0;  // 45 < |yaw| <= 60, reported, looser
constexpr double kNoisePx = 1.0;
constexpr double kPxPerMm = 1.6;  // face ~150 px between the ears, like a 360p clip

Landmarks2d ProjectWeak(const FaceTemplate& t, double pitch, double yaw, double roll, double noise_px,
                        std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, noise_px);
  WeakPerspectivePose pose{pitch, yaw, roll, kPxPerMm, {320, 240}};
  Landmarks2d lm;
  for (int i = 0; i < kNumLandmarks; ++i) {
    lm[i] = ProjectWeakPerspective(pose, t.markers_head[i]) + Eigen::Vector2d(n(rng), n(rng));
  }
  return lm;
}

TEST(FaceTemplateTest, StandInIsValidAndSymmetric) {
  const FaceTemplate t = StandInFaceTemplate();
  ASSERT_TRUE(t.Validate().ok());
  EXPECT_NEAR((t.markers_head[45] - t.markers_head[36]).norm(), 90.0, 1e-9);
  EXPECT_NEAR(t.markers_head[30].z(), -36.0, 1e-9);
  // Mirror pairs (eye corners 36/45, mouth corners 48/54) have opposite x.
  EXPECT_NEAR(t.markers_head[36].x(), -t.markers_head[45].x(), 0.1);
  EXPECT_NEAR(t.markers_head[48].x(), -t.markers_head[54].x(), 0.1);
  EXPECT_EQ(ExpressionFeatureSize(), 84);
}

TEST(FaceTemplateTest, ValidateRejectsFlippedDepth) {
  FaceTemplate t = StandInFaceTemplate();
  for (auto& m : t.markers_head) m.z() = -m.z();
  const absl::Status s = t.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), testing::HasSubstr("nose tip"));
}

TEST(SimilarityTest, RecoversKnownTransform) {
  std::vector<Eigen::Vector2d> src = {{0, 0}, {10, 0}, {0, 5}, {3, 7}};
  const double s = 2.5, a = 0.3;
  Eigen::Matrix2d R;
  R << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  std::vector<Eigen::Vector2d> dst;
  for (const auto& p : src) dst.push_back(s * R * p + Eigen::Vector2d(4, -2));
  absl::StatusOr<Similarity2d> t = FitSimilarity(src, dst);
  ASSERT_TRUE(t.ok()) << t.status();
  for (size_t i = 0; i < src.size(); ++i) EXPECT_LT((Apply(*t, src[i]) - dst[i]).norm(), 1e-9);
  const Similarity2d id = Compose(Invert(*t), *t);
  EXPECT_LT((id - Similarity2d::Identity()).norm(), 1e-9);
}

TEST(SimilarityTest, DegenerateInputIsAnError) {
  const absl::StatusOr<Similarity2d> t = FitSimilarity({{1, 1}, {1, 1}}, {{0, 0}, {2, 2}});
  EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(t.status().message(), testing::HasSubstr("coincide"));
}

TEST(PoseFitTest, ExactProjectionIsRecovered) {
  const FaceTemplate t = StandInFaceTemplate();
  std::mt19937_64 rng(1);
  absl::StatusOr<PoseFitResult> r = FitPose(ProjectWeak(t, 12.0, -33.0, 7.0, 0.0, rng), t);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_NEAR(r->pitch_deg, 12.0, 1e-3);
  EXPECT_NEAR(r->yaw_deg, -33.0, 1e-3);
  EXPECT_NEAR(r->roll_deg, 7.0, 1e-3);
  EXPECT_LT(r->rms_residual, 1e-4);
}

// The check: pitch in [-20, 20], yaw in [-60, 60], 1 px noise; mean error <= 2
// degrees for |yaw| <= 45 (each of pitch and yaw).
TEST(PoseFitTest, GridWithOnePixelNoise) {
  const FaceTemplate t = StandInFaceTemplate();
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> roll(-15.0, 15.0);
  double sum_p = 0, sum_y = 0, sum_p_wide = 0, sum_y_wide = 0;
  int n = 0, n_wide = 0;
  for (double pitch = -20; pitch <= 20; pitch += 5) {
    for (double yaw = -60; yaw <= 60; yaw += 5) {
      for (int rep = 0; rep < 4; ++rep) {
        absl::StatusOr<PoseFitResult> r = FitPose(ProjectWeak(t, pitch, yaw, roll(rng), kNoisePx, rng), t);
        ASSERT_TRUE(r.ok()) << r.status();
        const double ep = std::abs(r->pitch_deg - pitch), ey = std::abs(r->yaw_deg - yaw);
        if (std::abs(yaw) <= 45) {
          sum_p += ep;
          sum_y += ey;
          ++n;
        } else {
          sum_p_wide += ep;
          sum_y_wide += ey;
          ++n_wide;
        }
      }
    }
  }
  RecordProperty("mean_pitch_error_deg", std::to_string(sum_p / n));
  RecordProperty("mean_yaw_error_deg", std::to_string(sum_y / n));
  std::printf("|yaw|<=45: mean pitch err %.3f deg, yaw err %.3f deg (n=%d); 45<|yaw|<=60: %.3f, %.3f\n",
              sum_p / n, sum_y / n, n, sum_p_wide / n_wide, sum_y_wide / n_wide);
  EXPECT_LE(sum_p / n, kMaxMeanPoseErrorDeg);
  EXPECT_LE(sum_y / n, kMaxMeanPoseErrorDeg);
  EXPECT_LE(sum_p_wide / n_wide, kMaxMeanPoseErrorWideDeg);
  EXPECT_LE(sum_y_wide / n_wide, kMaxMeanPoseErrorWideDeg);
}

// A real camera: pinhole at 60 cm adds perspective the weak-perspective model ignores.
TEST(PoseFitTest, PinholeProjectionWithNoise) {
  const FaceTemplate t = StandInFaceTemplate();
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, kNoisePx);
  double sum = 0;
  int n = 0;
  for (double pitch = -20; pitch <= 20; pitch += 10) {
    for (double yaw = -45; yaw <= 45; yaw += 15) {
      PinholeView view;
      view.pitch_deg = pitch;
      view.yaw_deg = yaw;
      view.fx = view.fy = 400;  // face ~ 150 px across at 60 cm
      Landmarks2d lm = ProjectPinhole(t.markers_head, view);
      for (auto& p : lm) p += Eigen::Vector2d(noise(rng), noise(rng));
      absl::StatusOr<PoseFitResult> r = FitPose(lm, t);
      ASSERT_TRUE(r.ok());
      sum += 0.5 * (std::abs(r->pitch_deg - pitch) + std::abs(r->yaw_deg - yaw));
      ++n;
    }
  }
  EXPECT_LE(sum / n, kMaxMeanPoseErrorDeg);
}

TEST(FeaturesTest, ExpressionIsZeroForTemplateAndInvariantToSimilarity) {
  const FaceTemplate t = StandInFaceTemplate();
  Landmarks2d lm;
  for (int i = 0; i < kNumLandmarks; ++i) {
    lm[i] = 3.0 * Eigen::Rotation2Dd(0.4).toRotationMatrix() * t.markers_head[i].head<2>() + Eigen::Vector2d(100, 50);
  }
  absl::StatusOr<std::vector<float>> e = ComputeExpression(lm, t);
  ASSERT_TRUE(e.ok());
  ASSERT_EQ(e->size(), 84u);
  for (float v : *e) EXPECT_NEAR(v, 0.0f, 1e-4);
  // Opening the mouth (inner lower lip down 6 mm) shows in the mouth group only.
  for (int i : {65, 66, 67}) lm[i] += 3.0 * Eigen::Rotation2Dd(0.4).toRotationMatrix() * Eigen::Vector2d(0, 6);
  e = ComputeExpression(lm, t);
  ASSERT_TRUE(e.ok());
  double eye = 0, mouth = 0;
  for (int k = 0; k < 44; ++k) eye += std::abs((*e)[k]);
  for (int k = 44; k < 84; ++k) mouth += std::abs((*e)[k]);
  EXPECT_LT(eye, 1e-3);
  EXPECT_GT(mouth, 5.0);
}

TEST(FeaturesTest, LightingSeesALeftRightGradient) {
  const FaceTemplate t = StandInFaceTemplate();
  std::mt19937_64 rng(3);
  const Landmarks2d lm = ProjectWeak(t, 0, 0, 0, 0.0, rng);
  cv::Mat img(480, 640, CV_8UC3);
  for (int x = 0; x < img.cols; ++x) img.col(x).setTo(cv::Scalar(0, 0, std::min(255, x / 2)));  // red ramp
  absl::StatusOr<FaceFeatures> f = ComputeFeatures(img, lm, t);
  ASSERT_TRUE(f.ok()) << f.status();
  // Row 0: red increases left to right; green/blue are 0.
  EXPECT_LT(f->lighting[0], f->lighting[3 * 3]);
  EXPECT_NEAR(f->lighting[1], 0.0f, 1e-6);
  // Nose tip at x = 320 -> red ~160/255 around the centre cells.
  EXPECT_NEAR(0.5 * (f->lighting[3 * 1] + f->lighting[3 * 2]), 160.0 / 255.0, 0.02);
}

TEST(FeaturesTest, KnownGeometryUsesTheGivenPose) {
  const FaceTemplate t = StandInFaceTemplate();
  PinholeView view;
  view.pitch_deg = 10;
  view.yaw_deg = 30;
  const Landmarks2d lm = ProjectPinhole(t.markers_head, view);
  absl::StatusOr<FaceFeatures> f = FeaturesFromKnownGeometry(cv::Mat(), lm, 10, 30, t);
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(f->pitch_deg, 10);
  EXPECT_EQ(f->yaw_deg, 30);
  EXPECT_EQ(f->expression.size(), 84u);
  const std::vector<Eigen::VectorXf> levels = TreeLevels(*f);
  ASSERT_EQ(levels.size(), 3u);
  EXPECT_EQ(levels[0].size(), 2);
  EXPECT_EQ(levels[0][1], 30.0f);
  EXPECT_EQ(levels[1].size(), 36);
  EXPECT_EQ(levels[2].size(), 84);
}

TEST(AlignedCropTest, ImageFromCropMapsBackToTheSource) {
  const FaceTemplate t = StandInFaceTemplate();
  std::mt19937_64 rng(5);
  const Landmarks2d lm = ProjectWeak(t, 0, 0, 20, 0.0, rng);
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar(0, 0, 0));
  cv::circle(img, cv::Point(cvRound(lm[30].x()), cvRound(lm[30].y())), 3, cv::Scalar(255, 255, 255), -1);
  for (int size : {64, 128, 256, 384}) {
    absl::StatusOr<AlignedCrop> c = MakeAlignedCrop(img, lm, t, CropOptions{size, 1.5});
    ASSERT_TRUE(c.ok()) << c.status();
    EXPECT_EQ(c->image.cols, size);
    // The brightest crop pixel maps back onto the nose tip (within 2 source px).
    cv::Mat g;
    cv::cvtColor(c->image, g, cv::COLOR_BGR2GRAY);
    cv::Point at;
    cv::minMaxLoc(g, nullptr, nullptr, nullptr, &at);
    const Eigen::Vector2d back = Apply(c->image_from_crop, Eigen::Vector2d(at.x, at.y));
    // Tolerance: a disc-centre quantisation of one crop pixel plus 1 source pixel.
    const double source_px_per_crop_px = c->image_from_crop.leftCols<2>().col(0).norm();
    EXPECT_LT((back - lm[30]).norm(), 1.0 + source_px_per_crop_px) << "size " << size;
  }
  const absl::StatusOr<AlignedCrop> bad = MakeAlignedCrop(img, lm, t, CropOptions{100, 1.5});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), testing::HasSubstr("not one of 64, 128, 256, 384"));
}

TEST(EyesMouthMaskTest, CoversTheEyesAndMouthOnly) {
  const FaceTemplate t = StandInFaceTemplate();
  std::mt19937_64 rng(5);
  const Landmarks2d lm = ProjectWeak(t, 0, 10, 5, 0.0, rng);
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar(0, 0, 0));
  absl::StatusOr<AlignedCrop> c = MakeAlignedCrop(img, lm, t, CropOptions{128, 1.5});
  ASSERT_TRUE(c.ok()) << c.status();
  const Landmarks2d in_crop = LandmarksInCrop(lm, c->image_from_crop);
  // LandmarksInCrop inverts image_from_crop.
  EXPECT_LT((Apply(c->image_from_crop, in_crop[30]) - lm[30]).norm(), 1e-9);
  auto at = [](const cv::Mat& m, const Eigen::Vector2d& p) {
    return m.at<uint8_t>(cvRound(p.y()), cvRound(p.x()));
  };
  const cv::Mat mask = EyesMouthMask(in_crop, 128);
  ASSERT_EQ(mask.type(), CV_8UC1);
  ASSERT_EQ(mask.cols, 128);
  const Eigen::Vector2d left_eye = (in_crop[36] + in_crop[39]) / 2;
  const Eigen::Vector2d right_eye = (in_crop[42] + in_crop[45]) / 2;
  const Eigen::Vector2d mouth = (in_crop[48] + in_crop[54]) / 2;
  EXPECT_EQ(at(mask, left_eye), 255);
  EXPECT_EQ(at(mask, right_eye), 255);
  EXPECT_EQ(at(mask, mouth), 255);
  EXPECT_EQ(at(mask, in_crop[30]), 0) << "nose tip";
  EXPECT_EQ(at(mask, in_crop[8]), 0) << "chin";
  EXPECT_EQ(at(mask, in_crop[0]), 0) << "jaw line";
  // A few % of the crop, and growing the region covers more.
  const double fraction = cv::countNonZero(mask) / (128.0 * 128.0);
  EXPECT_GT(fraction, 0.02);
  EXPECT_LT(fraction, 0.25);
  EXPECT_GT(cv::countNonZero(EyesMouthMask(in_crop, 128, 0.4)), cv::countNonZero(mask));
  EXPECT_LT(cv::countNonZero(EyesMouthMask(in_crop, 128, 0.0)), cv::countNonZero(mask));
  Landmarks2d bad = in_crop;
  bad[50].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(cv::countNonZero(EyesMouthMask(bad, 128)), 0);
}

TEST(NormalizeImageTest, ConvertsSixteenBitAndGray) {
  cv::Mat in(10, 10, CV_16UC1, cv::Scalar(65535)), bgr, gray;
  std::string note;
  ASSERT_TRUE(NormalizeImage(in, &bgr, &gray, &note).ok());
  EXPECT_EQ(bgr.type(), CV_8UC3);
  EXPECT_EQ(gray.at<uint8_t>(0, 0), 255);
  EXPECT_THAT(note, testing::HasSubstr("16-bit"));
  EXPECT_THAT(note, testing::HasSubstr("grayscale"));
  const absl::Status s = NormalizeImage(cv::Mat(), &bgr, &gray, &note);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), testing::HasSubstr("empty"));
}

}  // namespace
}  // namespace avatar::face

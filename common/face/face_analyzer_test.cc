// Face analysis on real files (GRID clips, a portrait) and on bad input: grayscale,
// 16-bit, tiny, rotated, blurred, faceless and multi-face frames give reasons; nothing
// crashes. Also the JSON of `avatarctl analyze --json`.
#include "common/face/face_analyzer.h"

#include <cmath>
#include <random>

#include "common/face/analyze_file.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "opencv2/videoio.hpp"

namespace avatar::face {
namespace {

constexpr double kMinUsableFrameFraction = 0.95;  // issue #3: landmarks on >= 95 % of frames
// Tracked landmarks vs per-frame detection, mean over frames and points (source px, 360x288).
constexpr double kMaxTrackVsDetectMeanPx = 2.0;
constexpr double kMaxTrackVsDetectFrameMeanPx = 5.0;  // worst single frame
constexpr double kMaxFrontalPortraitAngleDeg = 15.0;

const char* const kGridClips[] = {"tests/data/grid/bbaf2n.mpg", "tests/data/grid/brbk7n.mpg"};
const char kPortrait[] = "tests/data/portraits/obama.jpg";

class FaceAnalyzerTest : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    absl::StatusOr<std::shared_ptr<const FaceModel>> m = FaceModel::Load();
    ASSERT_TRUE(m.ok()) << m.status();
    model_ = new std::shared_ptr<const FaceModel>(*m);
  }
  static std::shared_ptr<const FaceModel> model() { return *model_; }
  static FrameAnalysis AnalyzeOne(const cv::Mat& image, FaceAnalyzerOptions options = {}) {
    FaceAnalyzer a(model(), StandInFaceTemplate(), options);
    absl::StatusOr<FrameAnalysis> f = a.Analyze(image, 0);
    EXPECT_TRUE(f.ok()) << f.status();
    return f.ok() ? *f : FrameAnalysis{};
  }
  static cv::Mat GridFrame(int index) {
    cv::VideoCapture cap(kGridClips[0]);
    cv::Mat frame;
    for (int i = 0; i <= index; ++i) cap.read(frame);
    return frame;
  }
  static std::shared_ptr<const FaceModel>* model_;
};
std::shared_ptr<const FaceModel>* FaceAnalyzerTest::model_ = nullptr;

double MeanDistance(const Landmarks2d& a, const Landmarks2d& b) {
  double s = 0;
  for (int i = 0; i < kNumLandmarks; ++i) s += (a[i] - b[i]).norm();
  return s / kNumLandmarks;
}

TEST_F(FaceAnalyzerTest, ModelLoadErrorsSayWhat) {
  absl::StatusOr<std::shared_ptr<const FaceModel>> m = FaceModel::Load("/nonexistent/sp68.dat");
  EXPECT_EQ(m.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(m.status().message(), testing::HasSubstr("libdlib-data"));
  m = FaceModel::Load("tests/data/portraits/obama.jpg");
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), testing::HasSubstr("not a dlib shape predictor"));
}

TEST_F(FaceAnalyzerTest, GridClipsLandmarksAndTrackingAgreesWithDetection) {
  for (const char* clip : kGridClips) {
    AnalyzeOptions tracked, detected;
    detected.analyzer.track = false;
    absl::StatusOr<std::vector<FrameAnalysis>> t = AnalyzeFile(clip, tracked, model());
    absl::StatusOr<std::vector<FrameAnalysis>> d = AnalyzeFile(clip, detected, model());
    ASSERT_TRUE(t.ok()) << t.status();
    ASSERT_TRUE(d.ok()) << d.status();
    ASSERT_EQ(t->size(), d->size());
    ASSERT_GE(t->size(), 70u);  // 3 s at 25 fps
    int usable = 0, both = 0, tracked_frames = 0;
    double sum = 0, worst = 0, min_sharp = 1e9, max_resid = 0;
    for (size_t i = 0; i < t->size(); ++i) {
      const FrameAnalysis& a = (*t)[i];
      const FrameAnalysis& b = (*d)[i];
      usable += a.dropped == DropReason::kNone;
      tracked_frames += a.tracked;
      if (a.has_landmarks) {
        min_sharp = std::min(min_sharp, a.sharpness);
        max_resid = std::max(max_resid, a.features.pose_rms_residual);
      }
      if (a.has_landmarks && b.has_landmarks) {
        const double dist = MeanDistance(a.landmarks, b.landmarks);
        sum += dist;
        worst = std::max(worst, dist);
        ++both;
      }
    }
    const double fraction = static_cast<double>(usable) / t->size();
    std::printf("%s: %zu frames, usable %.1f%%, tracked %d, track-vs-detect mean %.2f px (worst frame %.2f), "
                "min sharpness %.1f, max pose residual %.2f mm, pose frame 0 (%.1f, %.1f)\n",
                clip, t->size(), 100 * fraction, tracked_frames, sum / std::max(1, both), worst, min_sharp,
                max_resid, (*t)[0].features.pitch_deg, (*t)[0].features.yaw_deg);
    EXPECT_GE(fraction, kMinUsableFrameFraction) << clip;
    EXPECT_GT(tracked_frames, static_cast<int>(t->size()) / 2) << clip << ": tracking should carry most frames";
    ASSERT_GT(both, 0);
    EXPECT_LE(sum / both, kMaxTrackVsDetectMeanPx) << clip;
    EXPECT_LE(worst, kMaxTrackVsDetectFrameMeanPx) << clip;
  }
}

TEST_F(FaceAnalyzerTest, PortraitIsFrontalWithCrop) {
  const cv::Mat img = cv::imread(kPortrait, cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(img.empty());
  FaceAnalyzerOptions o;
  o.crop_size_px = 256;
  const FrameAnalysis f = AnalyzeOne(img, o);
  EXPECT_EQ(f.dropped, DropReason::kNone) << f.note;
  ASSERT_TRUE(f.has_landmarks);
  std::printf("portrait: pitch %.1f yaw %.1f roll %.1f residual %.2f sharpness %.1f box %.0f px\n",
              f.features.pitch_deg, f.features.yaw_deg, f.features.roll_deg, f.features.pose_rms_residual,
              f.sharpness, f.face_box.width);
  EXPECT_LT(std::abs(f.features.yaw_deg), kMaxFrontalPortraitAngleDeg);
  EXPECT_LT(std::abs(f.features.pitch_deg), kMaxFrontalPortraitAngleDeg);
  ASSERT_TRUE(f.crop.has_value());
  EXPECT_EQ(f.crop->image.cols, 256);
  // The crop centre maps back inside the face box.
  const Eigen::Vector2d c = Apply(f.crop->image_from_crop, Eigen::Vector2d(127.5, 127.5));
  EXPECT_TRUE(f.face_box.contains(cv::Point2d(c.x(), c.y())));
}

TEST_F(FaceAnalyzerTest, GrayscaleAndSixteenBitInputsWork) {
  const cv::Mat img = cv::imread(kPortrait, cv::IMREAD_COLOR);
  cv::Mat gray, deep;
  cv::cvtColor(img, gray, cv::COLOR_BGR2GRAY);
  img.convertTo(deep, CV_16UC3, 257.0);
  const FrameAnalysis g = AnalyzeOne(gray);
  EXPECT_EQ(g.dropped, DropReason::kNone) << g.note;
  EXPECT_THAT(g.note, testing::HasSubstr("grayscale"));
  const FrameAnalysis d = AnalyzeOne(deep);
  EXPECT_EQ(d.dropped, DropReason::kNone) << d.note;
  EXPECT_THAT(d.note, testing::HasSubstr("16-bit"));
  const FrameAnalysis ref = AnalyzeOne(img);
  ASSERT_TRUE(ref.has_landmarks && d.has_landmarks);
  EXPECT_LT(MeanDistance(ref.landmarks, d.landmarks), 1.0);  // same pixels after conversion
}

TEST_F(FaceAnalyzerTest, TinyRotatedFacelessAndBlurredFramesGiveReasons) {
  const FrameAnalysis tiny = AnalyzeOne(cv::Mat(24, 32, CV_8UC3, cv::Scalar(90, 120, 150)));
  EXPECT_EQ(tiny.dropped, DropReason::kFaceTooSmall);
  EXPECT_THAT(tiny.note, testing::HasSubstr("32x24"));

  const cv::Mat img = cv::imread(kPortrait, cv::IMREAD_COLOR);
  cv::Mat small;
  cv::resize(img, small, cv::Size(), 0.12, 0.12, cv::INTER_AREA);  // face ~40 px
  const FrameAnalysis s = AnalyzeOne(small);
  EXPECT_TRUE(s.dropped == DropReason::kFaceTooSmall || s.dropped == DropReason::kNoFace)
      << DropReasonName(s.dropped);

  cv::Mat rotated;
  cv::rotate(img, rotated, cv::ROTATE_90_CLOCKWISE);
  const FrameAnalysis r = AnalyzeOne(rotated);
  // dlib's HOG detector is upright-only: a sideways face is reported, not mis-landmarked.
  EXPECT_EQ(r.dropped, DropReason::kNoFace);

  const FrameAnalysis flat = AnalyzeOne(cv::Mat(480, 640, CV_8UC3, cv::Scalar(128, 128, 128)));
  EXPECT_EQ(flat.dropped, DropReason::kNoFace);
  EXPECT_FALSE(flat.has_landmarks);
  cv::Mat noise(480, 640, CV_8UC3);
  cv::RNG rng(1);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  EXPECT_EQ(AnalyzeOne(noise).dropped, DropReason::kNoFace);

  cv::Mat blurred;
  cv::GaussianBlur(GridFrame(10), blurred, cv::Size(0, 0), 4.0);
  const FrameAnalysis b = AnalyzeOne(blurred);
  std::printf("blurred GRID frame: %s sharpness %.1f\n", std::string(DropReasonName(b.dropped)).c_str(),
              b.sharpness);
  EXPECT_TRUE(b.dropped == DropReason::kTooBlurred || b.dropped == DropReason::kNoFace)
      << DropReasonName(b.dropped);
  const FrameAnalysis sharp = AnalyzeOne(GridFrame(10));
  EXPECT_EQ(sharp.dropped, DropReason::kNone) << sharp.note;
  EXPECT_GT(sharp.sharpness, b.sharpness);

  // Empty input is the one error.
  FaceAnalyzer a(model(), StandInFaceTemplate());
  const absl::StatusOr<FrameAnalysis> e = a.Analyze(cv::Mat(), 3);
  EXPECT_EQ(e.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(e.status().message(), testing::HasSubstr("frame 3: empty image"));
}

TEST_F(FaceAnalyzerTest, TwoEqualFacesAreMultipleFaces) {
  const cv::Mat img = cv::imread(kPortrait, cv::IMREAD_COLOR);
  cv::Mat half, pair;
  cv::resize(img, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  cv::hconcat(half, half, pair);
  const FrameAnalysis f = AnalyzeOne(pair);
  EXPECT_EQ(f.dropped, DropReason::kMultipleFaces);
  EXPECT_THAT(f.note, testing::HasSubstr("2 faces"));
  // One face clearly larger: that one is the subject.
  cv::Mat quarter;
  cv::resize(img, quarter, cv::Size(), 0.25, 0.25, cv::INTER_AREA);
  cv::Mat canvas(half.rows, half.cols + quarter.cols, CV_8UC3, cv::Scalar(0, 0, 0));
  half.copyTo(canvas(cv::Rect(0, 0, half.cols, half.rows)));
  quarter.copyTo(canvas(cv::Rect(half.cols, 0, quarter.cols, quarter.rows)));
  const FrameAnalysis g = AnalyzeOne(canvas);
  EXPECT_EQ(g.dropped, DropReason::kNone) << g.note;
  EXPECT_LT(g.face_box.x + g.face_box.width, half.cols + 1.0);
}

TEST_F(FaceAnalyzerTest, ImplausibleLandmarksAreUnstable) {
  FaceAnalyzerOptions o;
  o.max_pose_residual_mm = 0.5;  // no real face fits the generic template this well
  const FrameAnalysis f = AnalyzeOne(cv::imread(kPortrait, cv::IMREAD_COLOR), o);
  EXPECT_EQ(f.dropped, DropReason::kLandmarksUnstable);
  EXPECT_THAT(f.note, testing::HasSubstr("pose fit residual"));
  EXPECT_TRUE(f.has_landmarks);  // kept for diagnosis
}

TEST_F(FaceAnalyzerTest, TrackReDetectsAfterAJump) {
  const cv::Mat img = cv::imread(kPortrait, cv::IMREAD_COLOR);
  cv::Mat half;
  cv::resize(img, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  cv::Mat a(720, 1280, CV_8UC3, cv::Scalar(40, 40, 40)), b = a.clone();
  half.copyTo(a(cv::Rect(100, 100, half.cols, half.rows)));
  half.copyTo(b(cv::Rect(600, 120, half.cols, half.rows)));  // the face jumps 500 px
  FaceAnalyzer analyzer(model(), StandInFaceTemplate());
  absl::StatusOr<FrameAnalysis> fa = analyzer.Analyze(a, 0);
  absl::StatusOr<FrameAnalysis> fb = analyzer.Analyze(b, 1);
  absl::StatusOr<FrameAnalysis> fc = analyzer.Analyze(b, 2);
  ASSERT_TRUE(fa.ok() && fb.ok() && fc.ok());
  ASSERT_EQ(fa->dropped, DropReason::kNone) << fa->note;
  ASSERT_EQ(fb->dropped, DropReason::kNone) << fb->note;
  EXPECT_FALSE(fb->tracked);  // re-detected, not tracked
  EXPECT_THAT(fb->note, testing::HasSubstr("re-detected"));
  // Same face content shifted by (500, 20) px: the landmarks moved with it.
  EXPECT_NEAR(fb->landmarks[30].x() - fa->landmarks[30].x(), 500.0, 3.0);
  EXPECT_NEAR(fb->landmarks[30].y() - fa->landmarks[30].y(), 20.0, 3.0);
  EXPECT_TRUE(fc->tracked);  // and the next frame tracks again
  EXPECT_LT(MeanDistance(fb->landmarks, fc->landmarks), 1.5);
}

TEST_F(FaceAnalyzerTest, RotatedPhotoSaysSo) {
  cv::Mat rotated;
  cv::rotate(cv::imread(kPortrait, cv::IMREAD_COLOR), rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  const std::string path = testing::TempDir() + "/rotated_portrait.jpg";
  ASSERT_TRUE(cv::imwrite(path, rotated));
  absl::StatusOr<std::vector<FrameAnalysis>> r = AnalyzeFile(path, AnalyzeOptions{}, model());
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->size(), 1u);
  EXPECT_EQ((*r)[0].dropped, DropReason::kNoFace);
  EXPECT_THAT((*r)[0].note, testing::HasSubstr("rotated 90 degrees clockwise"));
}

TEST_F(FaceAnalyzerTest, FilesThatAreNotMedia) {
  AnalyzeOptions o;
  absl::StatusOr<std::vector<FrameAnalysis>> r = AnalyzeFile("tests/data/nope.mp4", o, model());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(r.status().message(), testing::HasSubstr("no such file"));
  r = AnalyzeFile("tests/data/media/random.bin", o, model());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), testing::HasSubstr("random.bin"));
  r = AnalyzeFile("tests/data/media/empty.mp4", o, model());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), testing::HasSubstr("is empty"));
}

TEST_F(FaceAnalyzerTest, VideoWithNobodyGivesReasonsPerFrame) {
  const std::string path = testing::TempDir() + "/nobody.avi";
  {
    cv::VideoWriter w(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25, cv::Size(320, 240));
    ASSERT_TRUE(w.isOpened());
    cv::RNG rng(2);
    for (int i = 0; i < 10; ++i) {
      cv::Mat f(240, 320, CV_8UC3);
      rng.fill(f, cv::RNG::NORMAL, 128, 30);
      w.write(f);
    }
  }
  absl::StatusOr<std::vector<FrameAnalysis>> r = AnalyzeFile(path, AnalyzeOptions{}, model());
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->size(), 10u);
  for (const FrameAnalysis& f : *r) EXPECT_EQ(f.dropped, DropReason::kNoFace);
  const absl::Status s = RequireUsableFace(path, *r);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), testing::HasSubstr("no usable face"));
  EXPECT_THAT(s.message(), testing::HasSubstr("10 frames: 0 usable, no_face 10"));
}

TEST_F(FaceAnalyzerTest, AnalyzeToJsonHasTheDocumentedFields) {
  AnalyzeOptions o;
  o.max_frames = 12;
  absl::StatusOr<std::string> json = AnalyzeToJson(kGridClips[1], o);
  ASSERT_TRUE(json.ok()) << json.status();
  const nlohmann::json doc = nlohmann::json::parse(*json);
  ASSERT_EQ(doc["frames"].size(), 12u);
  const nlohmann::json& f = doc["frames"][5];
  EXPECT_EQ(f["frame"], 5);
  EXPECT_EQ(f["dropped"], "");
  ASSERT_EQ(f["landmarks"].size(), 68u);
  EXPECT_EQ(f["landmarks"][30].size(), 2u);
  EXPECT_GT(f["landmarks"][30][0].get<double>(), 100.0);  // nose tip inside the 360x288 frame
  EXPECT_LT(f["landmarks"][30][0].get<double>(), 260.0);
  EXPECT_EQ(f["lighting"].size(), 36u);
  EXPECT_TRUE(f["pitch_deg"].is_number());
  EXPECT_EQ(doc["template"], StandInFaceTemplate().name);
  EXPECT_TRUE(f["yaw_deg"].is_number());
  // A photo: one frame.
  json = AnalyzeToJson(kPortrait, o);
  ASSERT_TRUE(json.ok()) << json.status();
  EXPECT_EQ(nlohmann::json::parse(*json)["frames"].size(), 1u);
}

}  // namespace
}  // namespace avatar::face

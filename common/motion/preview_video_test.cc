#include "common/motion/preview_video.h"

#include <unistd.h>

#include <filesystem>
#include <memory>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/videoio.hpp>

#include "common/head/template_head.h"
#include "common/motion/random_rig_set.h"

namespace avatar::motion {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

constexpr int kFrames = 12;
constexpr int kPanel = 128;
constexpr double kMaxMeanAbsDiff = 12.0;  // 8-bit levels, mp4v at default quality

// Synthetic capture frames: the rig renders the "input", its labels and the "avatar".
std::vector<PreviewFrame> MakeFrames() {
  auto mesh = head::LoadTemplateHead();
  EXPECT_TRUE(mesh.ok()) << mesh.status();
  auto r = rig::BuildArkitRig(*mesh);
  EXPECT_TRUE(r.ok()) << r.status();
  static const head::HeadMesh* head = new head::HeadMesh(*std::move(mesh));
  static const rig::Rig* rig = new rig::Rig(*std::move(r));
  auto renderer = PosedHeadRenderer::Create(*head, *rig, kPanel, 18, 0.8);
  EXPECT_TRUE(renderer.ok()) << renderer.status();
  std::vector<PreviewFrame> frames;
  for (int i = 0; i < kFrames; ++i) {
    RigSample p;
    p.index = i;
    p.yaw_deg = -30 + 5 * i;
    p.weights = Eigen::VectorXf::Zero(52);
    p.weights[rig::kJawOpen] = i / static_cast<float>(kFrames);
    SegSample s;
    render::ImageF color;
    EXPECT_TRUE((*renderer)->Render(p, {}, &s, &color).ok());
    PreviewFrame f;
    f.input_bgr = cv::Mat(kPanel, kPanel, CV_8UC3);
    for (int y = 0; y < kPanel; ++y) {
      for (int x = 0; x < kPanel; ++x) {
        const float* c = color.at(x, y);
        f.input_bgr.at<cv::Vec3b>(y, x) = {cv::saturate_cast<uint8_t>(255 * c[2]),
                                           cv::saturate_cast<uint8_t>(255 * c[1]),
                                           cv::saturate_cast<uint8_t>(255 * c[0])};
      }
    }
    f.face_found = i != 4 && i != 5;
    f.labels = s.labels;
    f.avatar = color;
    frames.push_back(std::move(f));
  }
  return frames;
}

class PreviewCodecTest : public ::testing::TestWithParam<const char*> {};

TEST_P(PreviewCodecTest, WritesAnMp4ThatDecodesWithTheRightFramesAndSize) {
  const std::vector<PreviewFrame> frames = MakeFrames();
  const fs::path dir = fs::temp_directory_path() /
                       ("motion_preview_" + std::to_string(::getpid()) + GetParam());
  fs::create_directories(dir);
  const std::string path = (dir / "preview.mp4").string();
  PreviewOptions o;
  o.panel_height = kPanel;
  o.fps = 25;
  o.fourcc = GetParam();
  o.fallback_fourcc = "";  // test the codec itself
  auto writer = PreviewVideoWriter::Open(path, o);
  ASSERT_TRUE(writer.ok()) << writer.status();
  for (const PreviewFrame& f : frames) ASSERT_TRUE((*writer)->Add(f).ok());
  ASSERT_TRUE((*writer)->Close().ok());
  EXPECT_EQ((*writer)->frames(), kFrames);
  EXPECT_EQ((*writer)->fourcc_used(), GetParam());

  cv::VideoCapture cap(path);
  ASSERT_TRUE(cap.isOpened());
  int n = 0;
  cv::Mat img;
  while (cap.read(img)) {
    EXPECT_EQ(img.cols, 3 * kPanel);
    EXPECT_EQ(img.rows, kPanel);
    auto expected = ComposePreviewFrame(frames[n], o, kPanel, kPanel);
    ASSERT_TRUE(expected.ok());
    const double mad = cv::norm(img, *expected, cv::NORM_L1) / img.total() / 3;
    EXPECT_LT(mad, kMaxMeanAbsDiff) << "frame " << n;
    ++n;
  }
  EXPECT_EQ(n, kFrames);
  fs::remove_all(dir);
}
// mp4v: MPEG-4 part 2 (always in FFmpeg); avc1: H.264 through libx264 (browser-playable).
INSTANTIATE_TEST_SUITE_P(Codecs, PreviewCodecTest, ::testing::Values("mp4v", "avc1"));

TEST(PreviewVideoTest, PanelsShowContoursAndFaceLost) {
  const std::vector<PreviewFrame> frames = MakeFrames();
  PreviewOptions o;
  o.panel_height = kPanel;
  auto found = ComposePreviewFrame(frames[0], o, kPanel, kPanel);
  auto lost = ComposePreviewFrame(frames[4], o, kPanel, kPanel);
  ASSERT_TRUE(found.ok() && lost.ok());
  // Panel 1 is the input untouched in both.
  EXPECT_EQ(cv::norm((*found)(cv::Rect(0, 0, kPanel, kPanel)),
                     (*lost)(cv::Rect(0, 0, kPanel, kPanel)), cv::NORM_INF) > 0,
            true);  // different poses, different inputs
  // Panel 2 of a found frame has boundary pixels in exact region colours (e.g. the lips).
  const auto lip = head::RegionColor(head::Region::kUpperLip);
  const cv::Mat seg = (*found)(cv::Rect(kPanel, 0, kPanel, kPanel));
  int lip_pixels = 0;
  for (int y = 0; y < kPanel; ++y) {
    for (int x = 0; x < kPanel; ++x) {
      lip_pixels += seg.at<cv::Vec3b>(y, x) == cv::Vec3b(lip[2], lip[1], lip[0]);
    }
  }
  EXPECT_GT(lip_pixels, 5);
  // The lost frame's avatar panel carries the red "face lost" text over grey.
  const cv::Mat av = (*lost)(cv::Rect(2 * kPanel, 0, kPanel, kPanel));
  int red = 0;
  for (int y = 0; y < kPanel; ++y) {
    for (int x = 0; x < kPanel; ++x) {
      const cv::Vec3b p = av.at<cv::Vec3b>(y, x);
      red += p[2] > 150 && p[0] < 100;
    }
  }
  EXPECT_GT(red, 20);
}

TEST(PreviewVideoTest, FallsBackWhenTheFirstCodecIsUnavailable) {
  const std::vector<PreviewFrame> frames = MakeFrames();
  const fs::path dir = fs::temp_directory_path() /
                       ("motion_preview_fallback_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  PreviewOptions o;
  o.panel_height = kPanel;
  o.fourcc = "QQQQ";  // no such encoder
  auto writer = PreviewVideoWriter::Open((dir / "fallback.mp4").string(), o);
  ASSERT_TRUE(writer.ok());
  ASSERT_TRUE((*writer)->Add(frames[0]).ok());
  ASSERT_TRUE((*writer)->Close().ok());
  EXPECT_EQ((*writer)->fourcc_used(), "mp4v");
  cv::VideoCapture cap((dir / "fallback.mp4").string());
  EXPECT_EQ(cap.get(cv::CAP_PROP_FRAME_COUNT), 1);
  fs::remove_all(dir);
}

TEST(PreviewVideoTest, RejectsBadInput) {
  PreviewOptions o;
  o.fourcc = "mp4";
  auto w = PreviewVideoWriter::Open("/tmp/x.mp4", o);
  EXPECT_EQ(w.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(w.status().message(), HasSubstr("fourcc must have 4 characters"));

  PreviewFrame f;
  auto c = ComposePreviewFrame(f, PreviewOptions{}, 256, 256);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(c.status().message(), HasSubstr("8-bit 3-channel"));
  f.input_bgr = cv::Mat(64, 64, CV_8UC3, cv::Scalar(0, 0, 0));
  c = ComposePreviewFrame(f, PreviewOptions{}, 256, 256);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(c.status().message(), HasSubstr("needs a 1-channel label image"));

  auto bad_dir = PreviewVideoWriter::Open("/nonexistent_dir_motion/x.mp4", PreviewOptions{});
  ASSERT_TRUE(bad_dir.ok());
  f.face_found = false;
  const absl::Status s = (*bad_dir)->Add(f);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("cannot open a video writer"));
}

}  // namespace
}  // namespace avatar::motion

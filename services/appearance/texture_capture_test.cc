// Synthetic ground truth for texture capture (issue #6): a "video" of the template head
// rendered with a known texture at varied poses and lighting, landmarks projected from the
// model (with pixel noise), then CaptureTexture end to end: pose fits, U(I) renders, real
// splats, deepfake face pass, merge and fill. The real-pixel estimate must match the known
// texture in UV space where seen.
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "common/deepfake/model.h"
#include "common/deepfake/tiny_model_testing.h"
#include "common/head/landmarks68.h"
#include "common/head/template_head.h"
#include "common/render/renderer.h"
#include "common/render/turntable.h"
#include "common/texture/charts.h"
#include "common/texture/image_metrics.h"
#include "common/texture/texture_image.h"
#include "common/texture/texture_testing.h"
#include "services/appearance/evaluation.h"
#include "services/appearance/texture_capture.h"

namespace avatar {
namespace {

// Measured: unlit 51.2 dB, lit 20.7 dB over seen face texels (93 % seen; test output).
constexpr double kMinUnlitPsnrDb = 45.0;
constexpr double kMinLitPsnrDb = 18.0;
constexpr double kMinFaceCoverage = 0.6;  // of the face chart seen by the head pass
constexpr double kMaxFitRmsIod = 0.03;
// On clean frames the in-sample reference (a gathered estimate) comes within this of the
// exact texture (measured: 0.6 dB).
constexpr double kReferenceBelowTruthDb = 2.0;
constexpr double kLandmarkNoisePx = 0.5;

class TextureCaptureTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto head = head::LoadTemplateHead();
    ASSERT_TRUE(head.ok()) << head.status();
    head_ = new head::HeadMesh(*std::move(head));
    truth_ = new render::Texture(texture::testing::ProceduralTexture(512));
    // A tiny deepfake, trained for a step: the face pass runs for real but its output is
    // not meaningful, so the ground-truth check is on the real-pixel estimate.
    auto model = deepfake::testing::TrainTinyModel();
    ASSERT_TRUE(model.ok()) << model.status();
    model_ = model->release();
  }
  static void TearDownTestSuite() {
    delete model_;
    delete truth_;
    delete head_;
  }

  // Frames of the textured head at a yaw x pitch grid, 320x240 through the pose fit's
  // assumed 40° lens, with projected landmarks + noise.
  std::vector<RealView> MakeVideo(bool lit) {
    std::vector<RealView> frames;
    std::mt19937 rng(7);
    std::normal_distribution<double> noise(0.0, kLandmarkNoisePx);
    render::Renderer renderer;
    auto geometry = PrepareHeadGeometry(*head_);
    EXPECT_TRUE(geometry.ok()) << geometry.status();
    const render::RenderMesh& rm = geometry->mesh;
    const Eigen::Matrix3d flip = Eigen::Vector3d(1, -1, -1).asDiagonal();
    int k = 0;
    for (double pitch : {-12.0, 0.0, 12.0}) {
      for (double yaw : {-50.0, -25.0, 0.0, 25.0, 50.0}) {
        Eigen::Isometry3d cam_from_head = Eigen::Isometry3d::Identity();
        // The head frame's +Z toward the camera: face the camera, then turn.
        cam_from_head.linear() = flip * (Eigen::AngleAxisd(yaw * M_PI / 180, Eigen::Vector3d::UnitY()) *
                                         Eigen::AngleAxisd(-pitch * M_PI / 180, Eigen::Vector3d::UnitX()))
                                            .toRotationMatrix();
        cam_from_head.translation() = Eigen::Vector3d(0.01, -0.005, 0.55);
        const render::Camera cam = render::Camera::FromFov(320, 240, 40, cam_from_head);
        render::RenderOptions ro;
        ro.ambient = lit ? 0.45f : 1.0f;
        ro.diffuse = lit ? 0.55f : 0.0f;
        // Lighting varies over the "video": the light swings from left to right.
        ro.light_dir_cam = Eigen::Vector3f(-0.6f + 0.1f * k, -0.4f, -0.7f).normalized();
        ro.background = Eigen::Vector3f(0.1f, 0.4f, 0.7f);
        render::RenderOutputs out;
        EXPECT_TRUE(renderer.Render(rm, cam, truth_, nullptr, ro, {}, &out).ok());
        auto markers = head::PosedMarkers68(*head_, head_->positions, cam_from_head.linear());
        EXPECT_TRUE(markers.ok());
        RealView v;
        v.id = "synthetic/" + std::to_string(k++);
        v.image = texture::Bgr8FromRgb(out.color);
        for (int i = 0; i < 68; ++i) {
          v.landmarks[i] = cam.ProjectCam(cam_from_head * (*markers)[i]) +
                           Eigen::Vector2d(noise(rng), noise(rng));
        }
        frames.push_back(std::move(v));
      }
    }
    return frames;
  }

  // Untextured turntable renders (what the train stage's B side looks like).
  std::vector<RenderView> MakeRenders() {
    std::vector<RenderView> out;
    auto scene = render::HeadTurntableScene(*head_);
    EXPECT_TRUE(scene.ok());
    render::TurntableOptions tt;
    tt.count = 4;
    tt.yaw_min_deg = -40;
    tt.yaw_max_deg = 40;
    auto samples = render::RenderTurntableSamples(*scene, tt);
    EXPECT_TRUE(samples.ok());
    for (auto& s : *samples) {
      RenderView v;
      v.index = s.index;
      v.camera = s.camera;
      v.color = texture::Bgr8FromRgb(s.color);
      for (int i = 0; i < 68; ++i) v.landmarks[i] = s.landmarks[i].pixel.cast<double>();
      out.push_back(std::move(v));
    }
    return out;
  }

  // PSNR of an estimate against the known texture over seen texels of the face chart.
  double FacePsnr(const texture::TextureEstimate& e, double* coverage) {
    auto charts = texture::ChartOfTriangle(*head_);
    auto texel_chart = texture::RasterizeCharts(head_->uvs, head_->triangles, *charts, 512);
    EXPECT_TRUE(texel_chart.ok());
    cv::Mat mask = cv::Mat::zeros(512, 512, CV_8U);
    int face = 0;
    for (int y = 0; y < 512; ++y) {
      for (int x = 0; x < 512; ++x) {
        if (texel_chart->at<uint8_t>(y, x) != texture::kFaceChart) continue;
        ++face;
        if (e.confidence.at<float>(y, x) > 0) mask.at<uint8_t>(y, x) = 255;
      }
    }
    *coverage = static_cast<double>(cv::countNonZero(mask)) / face;
    auto psnr = texture::MaskedPsnr(e.color, texture::testing::TextureToBgr(*truth_), mask);
    EXPECT_TRUE(psnr.ok()) << psnr.status();
    return psnr.ok() ? *psnr : 0;
  }

  CapturedTexture Capture(const std::vector<RealView>& frames) {
    std::vector<RenderView> renders = MakeRenders();
    TextureCaptureOptions o;
    o.texture_size = 512;
    o.face_views = static_cast<int>(renders.size());
    o.head_views = static_cast<int>(frames.size());
    o.gather.max_radius_texels = 4;
    std::vector<int> match(renders.size(), 0);
    auto captured = CaptureTexture(*head_, *model_, renders, frames, match, o);
    EXPECT_TRUE(captured.ok()) << captured.status();
    return captured.ok() ? *std::move(captured) : CapturedTexture();
  }

  std::vector<RealView> FirstUnlitFrames(int n) {
    std::vector<RealView> frames = MakeVideo(/*lit=*/false);
    frames.resize(std::min<size_t>(frames.size(), n));
    return frames;
  }

  static render::Texture GreyTexture() {
    render::Texture grey;
    grey.width = grey.height = 8;
    grey.rgb.assign(8 * 8 * 3, 0.5f);
    return grey;
  }

  static head::HeadMesh* head_;
  static render::Texture* truth_;
  static deepfake::DeepfakeModel* model_;
};

head::HeadMesh* TextureCaptureTest::head_ = nullptr;
render::Texture* TextureCaptureTest::truth_ = nullptr;
deepfake::DeepfakeModel* TextureCaptureTest::model_ = nullptr;

TEST_F(TextureCaptureTest, UnlitVideoRecoversKnownTexture) {
  CapturedTexture c = Capture(MakeVideo(/*lit=*/false));
  ASSERT_FALSE(c.texture.empty());
  EXPECT_LT(c.head_fit_rms_iod, kMaxFitRmsIod);
  double coverage = 0;
  const double psnr = FacePsnr(c.head, &coverage);
  std::printf("unlit: face PSNR %.1f dB over %.0f%% of the face chart, fit rms %.4f iod\n", psnr,
              100 * coverage, c.head_fit_rms_iod);
  EXPECT_GE(psnr, kMinUnlitPsnrDb);
  EXPECT_GE(coverage, kMinFaceCoverage);
  // The merged and filled texture has every texel set, the baseline too.
  EXPECT_EQ(c.texture.type(), CV_8UC3);
  EXPECT_EQ(c.texture.size(), cv::Size(512, 512));
  EXPECT_EQ(c.baseline.size(), cv::Size(512, 512));
  EXPECT_GT(c.face_photons, 0);
  EXPECT_EQ(c.side_by_side.cols, 3 * 128);
}

TEST_F(TextureCaptureTest, LitVideoStaysCloseToKnownTexture) {
  CapturedTexture c = Capture(MakeVideo(/*lit=*/true));
  double coverage = 0;
  const double psnr = FacePsnr(c.head, &coverage);
  std::printf("lit: face PSNR %.1f dB over %.0f%% of the face chart\n", psnr, 100 * coverage);
  // Shading is baked into what the camera saw; the estimate keeps it (no de-lighting).
  EXPECT_GE(psnr, kMinLitPsnrDb);
}

TEST_F(TextureCaptureTest, EvaluationPrefersTheTrueTexture) {
  // Rendering the known texture through the fitted poses reproduces the unlit frames far
  // better than a flat grey texture: the evaluation measures what it claims.
  const std::vector<RealView> held_out = FirstUnlitFrames(5);
  const render::Texture grey = GreyTexture();
  auto ev = EvaluateTextures(*head_, *truth_, grey, held_out, EvaluationOptions{});
  ASSERT_TRUE(ev.ok()) << ev.status();
  std::printf("evaluation: true texture %.1f dB, grey %.1f dB\n", ev->mean_psnr_ours,
              ev->mean_psnr_baseline);
  EXPECT_EQ(ev->frames.size(), 5u);
  EXPECT_GT(ev->mean_psnr_ours, ev->mean_psnr_baseline + 6.0);
  EXPECT_GT(ev->mean_ssim_ours, ev->mean_ssim_baseline);
}

TEST_F(TextureCaptureTest, InSampleReferenceComesCloseToTheTrueTexture) {
  // The reference splats the scored frames themselves: on unlit frames of a known texture it
  // scores close to that texture and far above grey, and it is reported with its headroom.
  const std::vector<RealView> held_out = FirstUnlitFrames(5);
  const render::Texture grey = GreyTexture();
  TextureCaptureOptions splatting;
  splatting.texture_size = 512;
  auto reference = BuildReferenceTexture(*head_, held_out, EvaluationOptions{}, splatting);
  ASSERT_TRUE(reference.ok()) << reference.status();
  EXPECT_EQ(reference->width, 512);
  auto ev = EvaluateTextures(*head_, *truth_, grey, held_out, EvaluationOptions{}, nullptr, &*reference);
  ASSERT_TRUE(ev.ok()) << ev.status();
  std::printf("reference: %.1f dB, true texture %.1f dB, grey %.1f dB\n", ev->mean_psnr_reference,
              ev->mean_psnr_ours, ev->mean_psnr_baseline);
  ASSERT_TRUE(ev->has_reference);
  EXPECT_GT(ev->mean_psnr_reference, ev->mean_psnr_baseline + 6.0);
  EXPECT_GT(ev->mean_psnr_reference, ev->mean_psnr_ours - kReferenceBelowTruthDb);
  const nlohmann::json j = ev->ToJson();
  EXPECT_NEAR(j["in_sample_reference"]["headroom_over_baseline_db"].get<double>(),
              ev->mean_psnr_reference - ev->mean_psnr_baseline, 1e-9);
  EXPECT_TRUE(j["frames"][0].contains("psnr_reference_db"));
  // Without a reference the report says nothing about one.
  auto plain = EvaluateTextures(*head_, *truth_, grey, held_out, EvaluationOptions{});
  ASSERT_TRUE(plain.ok()) << plain.status();
  EXPECT_FALSE(plain->ToJson().contains("in_sample_reference"));
  EXPECT_EQ(BuildReferenceTexture(*head_, {}, EvaluationOptions{}, splatting).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST_F(TextureCaptureTest, BadInputIsRejected) {
  TextureCaptureOptions o;
  auto none = CaptureTexture(*head_, *model_, {}, {}, {}, o);
  EXPECT_EQ(none.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(none.status().message().find("no renders"), std::string::npos);
  o.min_view_cos = 1.5f;
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  auto ev = EvaluateTextures(*head_, *truth_, *truth_, {}, EvaluationOptions{});
  EXPECT_EQ(ev.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(ev.status().message().find("held-out"), std::string::npos);
}

}  // namespace
}  // namespace avatar

// Real-data check of FitShape: dlib landmarks (common/face) on a GRID clip.
#include <algorithm>
#include <cmath>
#include <optional>
#include <cstdio>
#include <memory>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/videoio.hpp>

#include "common/face/face_analyzer.h"
#include "common/face/face_template.h"
#include "common/fit/expression_fit.h"
#include "common/fit/rigid_fit.h"
#include "common/fit/shape_fit.h"
#include "common/head/template_head.h"
#include "common/rig/rig.h"

namespace avatar::fit {
namespace {

constexpr char kClip[] = "tests/data/grid/bbaf2n.mpg";
constexpr int kFrames = 20;
constexpr int kFrameStride = 3;  // ~0.1 s apart at 25 fps: some head motion, few duplicates
// GRID speakers are frontal and talk: the template + pose should already be within ~5 % of
// the inter-ocular distance, and personalisation must do better.
constexpr double kMaxTemplateRmsIod = 0.08;
constexpr double kMinImprovement = 1.5;  // before / after (measured 2.2)
constexpr double kMinEdgeRatio = 0.65;  // fitted / template edge length: no tears or folds
constexpr double kMaxEdgeRatio = 1.5;

struct ClipLandmarks {
  std::vector<FrameLandmarks> all;  // every usable frame, in order
  std::vector<FrameLandmarks> strided;  // kFrames of them, kFrameStride apart
};

// dlib landmarks of the clip (tracked, as the product analyses video), computed once.
const ClipLandmarks& Clip() {
  static const ClipLandmarks* clip = [] {
    auto* c = new ClipLandmarks;
    absl::StatusOr<std::shared_ptr<const face::FaceModel>> model =
        face::FaceModel::Load(face::kDefaultShapePredictorPath);
    EXPECT_TRUE(model.ok()) << model.status();
    if (!model.ok()) return c;
    face::FaceAnalyzer analyzer(*model, face::StandInFaceTemplate());
    cv::VideoCapture cap(kClip);
    EXPECT_TRUE(cap.isOpened()) << kClip;
    cv::Mat image;
    for (int i = 0; cap.read(image); ++i) {
      absl::StatusOr<face::FrameAnalysis> a = analyzer.Analyze(image, i);
      EXPECT_TRUE(a.ok()) << a.status();
      if (!a.ok() || a->dropped != face::DropReason::kNone) continue;
      FrameLandmarks f;
      for (int l = 0; l < head::kNumLandmarks68; ++l) f.landmarks_px[l] = a->landmarks[l];
      f.width = image.cols;
      f.height = image.rows;
      c->all.push_back(f);
      if (i % kFrameStride == 0 && static_cast<int>(c->strided.size()) < kFrames) {
        c->strided.push_back(f);
      }
    }
    return c;
  }();
  return *clip;
}

TEST(FitGridTest, PersonalisationFitsRealLandmarksBetter) {
  const std::vector<FrameLandmarks>& frames = Clip().strided;
  ASSERT_EQ(static_cast<int>(frames.size()), kFrames);

  absl::StatusOr<head::HeadMesh> mesh = head::LoadTemplateHead();
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  absl::StatusOr<ShapeFit> fit = FitShape(*mesh, frames);
  ASSERT_TRUE(fit.ok()) << fit.status();
  const ShapeFitReport& r = fit->report;
  std::printf("GRID %s: %d/%d frames, rms/iod %.4f -> %.4f, scale %.3f %.3f %.3f, "
              "displacement mean %.1f max %.1f mm\n",
              kClip, r.frames_used, r.frames_in, r.rms_iod_before, r.rms_iod_after,
              r.scale.x(), r.scale.y(), r.scale.z(), 1e3 * r.mean_displacement_m,
              1e3 * r.max_displacement_m);
  EXPECT_EQ(r.frames_used, kFrames);
  EXPECT_LT(r.rms_iod_before, kMaxTemplateRmsIod);
  EXPECT_GE(r.rms_iod_before / r.rms_iod_after, kMinImprovement);
  std::printf("GRID mesh: %d flipped triangles, edge ratio %.3f..%.3f\n", r.flipped_triangles,
              r.min_edge_ratio, r.max_edge_ratio);
  EXPECT_EQ(r.flipped_triangles, 0);
  EXPECT_GE(r.min_edge_ratio, kMinEdgeRatio);
  EXPECT_LE(r.max_edge_ratio, kMaxEdgeRatio);
  for (size_t i = 0; i < frames.size(); ++i) {
    // Real poses: the head is in front of the camera and roughly facing it.
    const Eigen::Isometry3d& pose = fit->frames[i].camera.cam_from_world;
    EXPECT_GT(pose.translation().z(), 0.1);
    EXPECT_LT((pose.linear() * Eigen::Vector3d::UnitZ()).z(), -0.7) << "frame " << i;
  }
}

TEST(FitGridTest, JawOpenFollowsTheSpeakersMouth) {
  // GRID speakers talk: the fitted jawOpen must follow the inner-lip gap (62-66) / IOD.
  constexpr double kMinCorrelation = 0.7;
  const std::vector<FrameLandmarks>& frames = Clip().all;
  ASSERT_GE(frames.size(), 50u);
  absl::StatusOr<head::HeadMesh> mesh = head::LoadTemplateHead();
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  absl::StatusOr<rig::Rig> rig = rig::BuildArkitRig(*mesh);
  ASSERT_TRUE(rig.ok()) << rig.status();
  absl::StatusOr<ExpressionFitter> fitter = ExpressionFitter::Create(*mesh, *rig);
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  std::vector<double> jaw, gap;
  std::optional<Eigen::Isometry3d> pose;
  for (const FrameLandmarks& f : frames) {
    absl::StatusOr<ExpressionFit> fit =
        fitter->Fit(f.landmarks_px, f.width, f.height, {}, pose);
    ASSERT_TRUE(fit.ok()) << fit.status();
    pose = fit->pose.camera.cam_from_world;
    jaw.push_back(fit->weights(rig::kJawOpen));
    gap.push_back((f.landmarks_px[62] - f.landmarks_px[66]).norm() /
                  InterOcularPx(f.landmarks_px));
  }
  const auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return s / v.size();
  };
  const double mj = mean(jaw), mg = mean(gap);
  double sjg = 0, sjj = 0, sgg = 0;
  for (size_t i = 0; i < jaw.size(); ++i) {
    sjg += (jaw[i] - mj) * (gap[i] - mg);
    sjj += (jaw[i] - mj) * (jaw[i] - mj);
    sgg += (gap[i] - mg) * (gap[i] - mg);
  }
  const double corr = sjg / std::sqrt(sjj * sgg + 1e-30);
  std::printf("GRID expression: %zu frames, jawOpen mean %.3f max %.3f, lip-gap corr %.3f\n",
              jaw.size(), mj, *std::max_element(jaw.begin(), jaw.end()), corr);
  EXPECT_GE(corr, kMinCorrelation);
}

}  // namespace
}  // namespace avatar::fit

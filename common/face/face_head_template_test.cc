// The face features on the template head's own 68 markers (common/head/landmarks68.h)
// through FaceTemplateFromHeadMarkers: the same pose-fit check as with the stand-in, and
// real frames give similar poses with either template.
#include <cmath>
#include <random>

#include "common/face/analyze_file.h"
#include "common/face/face_template.h"
#include "common/face/pose_fit.h"
#include "common/head/landmarks68.h"
#include "common/head/template_head.h"
#include "gtest/gtest.h"

namespace avatar::face {
namespace {

constexpr double kMaxMeanPoseErrorDeg = 2.0;  // issue #3 check, |yaw| <= 45, 1 px noise
constexpr double kPxPerMm = 1.6;
// Stand-in vs head template on the same real frames. The two define "frontal" slightly
// differently (dlib's mean annotation vs the mesh's landmark points), which shows as a
// constant pitch offset (measured ~ -6..-8 deg); yaw must agree and the offset must be
// constant, else the adapter's axes are wrong.
constexpr double kMaxYawDisagreementDeg = 3.0;
constexpr double kMaxPitchOffsetDeg = 12.0;
constexpr double kMaxPitchOffsetSpreadDeg = 2.0;  // std over a clip

absl::StatusOr<FaceTemplate> HeadTemplate() {
  absl::StatusOr<head::HeadMesh> mesh = head::LoadTemplateHead();
  if (!mesh.ok()) return mesh.status();
  absl::StatusOr<std::array<Eigen::Vector3d, head::kNumLandmarks68>> markers = head::TemplateMarkers68(*mesh);
  if (!markers.ok()) return markers.status();
  return FaceTemplateFromHeadMarkers(*markers, "template head (MediaPipe canonical mesh) markers");
}

TEST(HeadTemplateTest, AdapterGivesAValidTemplate) {
  absl::StatusOr<FaceTemplate> t = HeadTemplate();
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_TRUE(t->Validate().ok()) << t->Validate();
  // Image-right is +x: the subject's left eye outer corner (45) is right of 36; chin below.
  EXPECT_GT(t->markers_head[45].x(), t->markers_head[36].x());
  EXPECT_GT(t->markers_head[8].y(), t->markers_head[30].y());
  const double biocular = (t->markers_head[45] - t->markers_head[36]).norm();
  std::printf("head template: biocular %.1f mm, nose tip depth vs eye corners %.1f mm\n", biocular,
              t->markers_head[30].z() - 0.5 * (t->markers_head[36].z() + t->markers_head[45].z()));
  EXPECT_GT(biocular, 70.0);
  EXPECT_LT(biocular, 110.0);
}

TEST(HeadTemplateTest, PoseGridWithOnePixelNoise) {
  absl::StatusOr<FaceTemplate> t = HeadTemplate();
  ASSERT_TRUE(t.ok()) << t.status();
  std::mt19937_64 rng(42);
  std::normal_distribution<double> noise(0.0, 1.0);
  double sum_p = 0, sum_y = 0;
  int n = 0;
  for (double pitch = -20; pitch <= 20; pitch += 5) {
    for (double yaw = -45; yaw <= 45; yaw += 5) {
      WeakPerspectivePose pose{pitch, yaw, 0.0, kPxPerMm, {320, 240}};
      Landmarks2d lm;
      for (int i = 0; i < kNumLandmarks; ++i) {
        lm[i] = ProjectWeakPerspective(pose, t->markers_head[i]) + Eigen::Vector2d(noise(rng), noise(rng));
      }
      absl::StatusOr<PoseFitResult> r = FitPose(lm, *t);
      ASSERT_TRUE(r.ok());
      sum_p += std::abs(r->pitch_deg - pitch);
      sum_y += std::abs(r->yaw_deg - yaw);
      ++n;
    }
  }
  std::printf("head template: mean pitch error %.3f, yaw error %.3f deg\n", sum_p / n, sum_y / n);
  EXPECT_LE(sum_p / n, kMaxMeanPoseErrorDeg);
  EXPECT_LE(sum_y / n, kMaxMeanPoseErrorDeg);
}

TEST(HeadTemplateTest, RealFramesAgreeWithTheStandIn) {
  absl::StatusOr<FaceTemplate> head_t = HeadTemplate();
  ASSERT_TRUE(head_t.ok()) << head_t.status();
  const FaceTemplate stand_in = StandInFaceTemplate();
  absl::StatusOr<std::shared_ptr<const FaceModel>> model = FaceModel::Load();
  ASSERT_TRUE(model.ok());
  AnalyzeOptions o;
  o.max_frames = 25;
  for (const char* path : {"tests/data/grid/bbaf2n.mpg", "tests/data/portraits/obama.jpg"}) {
    absl::StatusOr<std::vector<FrameAnalysis>> a = AnalyzeFile(path, o, *model, &stand_in);
    absl::StatusOr<std::vector<FrameAnalysis>> b = AnalyzeFile(path, o, *model, &*head_t);
    ASSERT_TRUE(a.ok() && b.ok());
    double dp = 0, dp2 = 0, dy = 0, res_a = 0, res_b = 0;
    int n = 0;
    for (size_t i = 0; i < a->size(); ++i) {
      if (!(*a)[i].has_landmarks || !(*b)[i].has_landmarks) continue;
      const double d = (*b)[i].features.pitch_deg - (*a)[i].features.pitch_deg;
      dp += d;
      dp2 += d * d;
      dy += std::abs((*a)[i].features.yaw_deg - (*b)[i].features.yaw_deg);
      res_a += (*a)[i].features.pose_rms_residual;
      res_b += (*b)[i].features.pose_rms_residual;
      ++n;
    }
    ASSERT_GT(n, 0);
    const double offset = dp / n, spread = std::sqrt(std::max(0.0, dp2 / n - offset * offset));
    std::printf("%s: head minus stand-in pitch %.2f deg (std %.2f), |d yaw| %.2f deg; residual %.2f vs %.2f mm\n",
                path, offset, spread, dy / n, res_a / n, res_b / n);
    EXPECT_LE(std::abs(offset), kMaxPitchOffsetDeg) << path;
    EXPECT_LE(spread, kMaxPitchOffsetSpreadDeg) << path;
    EXPECT_LE(dy / n, kMaxYawDisagreementDeg) << path;
  }
}

}  // namespace
}  // namespace avatar::face

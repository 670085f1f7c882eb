#include "common/fit/shape_fit.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/fit/synthetic_scene.h"
#include "common/head/template_head.h"

namespace avatar::fit {
namespace {

using ::avatar::fit::testing::GroundTruthShape;
using ::avatar::fit::testing::MakeViews;
using ::avatar::fit::testing::ToFrames;
using ::testing::HasSubstr;

// 30 views (yaw ±50°, pitch ±15°, 0.45-0.9 m), 1 px noise, ground truth of synthetic_scene.h.
constexpr double kMinRmsReductionFactor = 1.5;  // rms_iod before / after
constexpr double kMinMarkerErrorReductionFactor = 1.5;  // template vs fitted, vs truth
constexpr double kMinEdgeRatio = 0.7;  // fitted / template edge length, every edge
constexpr double kMaxEdgeRatio = 1.4;
constexpr int kMaxFlippedTriangles = 0;

class ShapeFitTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    absl::StatusOr<head::HeadMesh> m = head::LoadTemplateHead();
    ASSERT_TRUE(m.ok()) << m.status();
    mesh_ = new head::HeadMesh(*std::move(m));
  }
  static const head::HeadMesh& mesh() { return *mesh_; }
  static head::HeadMesh* mesh_;
};
head::HeadMesh* ShapeFitTest::mesh_ = nullptr;

// RMS distance of the 68 frontal markers of `a` to those of `b` after the best similarity
// (absolute size is not observable without known intrinsics and distance).
double MarkerErrorM(const Eigen::Matrix3Xf& a, const Eigen::Matrix3Xf& b) {
  const auto ma = *head::Markers68(a);
  const auto mb = *head::Markers68(b);
  Eigen::Matrix3Xd pa(3, 68), pb(3, 68);
  for (int i = 0; i < 68; ++i) {
    pa.col(i) = ma[i];
    pb.col(i) = mb[i];
  }
  const Eigen::Matrix4d t = Eigen::umeyama(pa, pb, true);
  const Eigen::Matrix3Xd aligned =
      (t.topLeftCorner<3, 3>() * pa).colwise() + t.topRightCorner<3, 1>();
  return std::sqrt((aligned - pb).colwise().squaredNorm().mean());
}

Eigen::Vector3f Normal(const Eigen::Matrix3Xf& p, const Eigen::Vector3i& t) {
  return (p.col(t(1)) - p.col(t(0))).cross(p.col(t(2)) - p.col(t(0)));
}

TEST_F(ShapeFitTest, RecoversASyntheticPersonFromThirtyViews) {
  const Eigen::Matrix3Xf truth = GroundTruthShape(mesh());
  const auto views = MakeViews(mesh(), truth, 30, 50.0, 1.0, 21);
  int progress_calls = 0;
  absl::StatusOr<ShapeFit> fit = FitShape(mesh(), ToFrames(views), {}, nullptr,
                                          [&](double, const std::string&) { ++progress_calls; });
  ASSERT_TRUE(fit.ok()) << fit.status();
  const ShapeFitReport& r = fit->report;
  const double err_template = MarkerErrorM(mesh().positions, truth);
  const double err_fit = MarkerErrorM(fit->positions, truth);
  std::printf("shape: rms/iod %.4f -> %.4f (%d/%d frames); marker error vs truth %.2f -> "
              "%.2f mm; scale %.3f %.3f %.3f; displacement mean %.1f max %.1f mm, field max "
              "%.1f mm\n",
              r.rms_iod_before, r.rms_iod_after, r.frames_used, r.frames_in,
              1e3 * err_template, 1e3 * err_fit, r.scale.x(), r.scale.y(), r.scale.z(),
              1e3 * r.mean_displacement_m, 1e3 * r.max_displacement_m, 1e3 * r.max_field_m);
  EXPECT_EQ(r.frames_used, 30);
  EXPECT_GT(progress_calls, 1);
  EXPECT_GE(r.rms_iod_before / r.rms_iod_after, kMinRmsReductionFactor);
  EXPECT_GE(err_template / err_fit, kMinMarkerErrorReductionFactor);
  EXPECT_GT(r.scale.x() / r.scale.y(), 1.03) << "the 8 % wider face must show in sx/sy";

  // Clean mesh: no triangle turns over, no edge stretches or shrinks much, seams and
  // mirror pairs stay together.
  int flipped = 0;
  double min_ratio = 1e9, max_ratio = 0;
  for (int t = 0; t < mesh().num_triangles(); ++t) {
    const Eigen::Vector3i tri = mesh().triangles.col(t);
    const Eigen::Vector3f n0 = Normal(mesh().positions, tri);
    if (n0.norm() < 1e-10f) continue;  // degenerate in the template already
    if (n0.dot(Normal(fit->positions, tri)) <= 0) ++flipped;
    for (int k = 0; k < 3; ++k) {
      const int a = tri(k), b = tri((k + 1) % 3);
      const float l0 = (mesh().positions.col(a) - mesh().positions.col(b)).norm();
      if (l0 < 1e-6f) continue;
      const double ratio = (fit->positions.col(a) - fit->positions.col(b)).norm() / l0;
      min_ratio = std::min(min_ratio, ratio);
      max_ratio = std::max(max_ratio, ratio);
    }
  }
  std::printf("shape: %d flipped triangles, edge ratio %.3f..%.3f\n", flipped, min_ratio,
              max_ratio);
  EXPECT_LE(flipped, kMaxFlippedTriangles);
  EXPECT_EQ(r.flipped_triangles, flipped);
  EXPECT_NEAR(r.min_edge_ratio, min_ratio, 1e-6);
  EXPECT_GE(min_ratio, kMinEdgeRatio);
  EXPECT_LE(max_ratio, kMaxEdgeRatio);
  double weld_gap = 0, mirror_gap = 0;
  for (int v = 0; v < mesh().num_vertices(); ++v) {
    weld_gap = std::max(weld_gap, double((fit->positions.col(v) -
                                          fit->positions.col(mesh().weld[v])).norm()));
    Eigen::Vector3f m = fit->positions.col(mesh().mirror[v]);
    m.x() = -m.x();
    const Eigen::Vector3f m0 = mesh().positions.col(v) -
                               Eigen::Vector3f(-mesh().positions(0, mesh().mirror[v]),
                                               mesh().positions(1, mesh().mirror[v]),
                                               mesh().positions(2, mesh().mirror[v]));
    // Displacements mirror exactly; the template's own asymmetry m0 is kept.
    mirror_gap = std::max(mirror_gap, double((fit->positions.col(v) - m - m0).norm()));
  }
  EXPECT_LT(weld_gap, 1e-7);
  EXPECT_LT(mirror_gap, 1e-5);
}

TEST_F(ShapeFitTest, WrongFieldOfViewStillHelps) {
  // Real video has unknown intrinsics: views made at 40°, fitted assuming 55°.
  const Eigen::Matrix3Xf truth = GroundTruthShape(mesh());
  const auto views = MakeViews(mesh(), truth, 30, 50.0, 1.0, 21);
  ShapeFitOptions options;
  options.rigid.fov_x_deg = 55.0;
  absl::StatusOr<ShapeFit> fit = FitShape(mesh(), ToFrames(views), options);
  ASSERT_TRUE(fit.ok()) << fit.status();
  const double err_template = MarkerErrorM(mesh().positions, truth);
  const double err_fit = MarkerErrorM(fit->positions, truth);
  std::printf("shape, fov 55 vs true 40: rms/iod %.4f -> %.4f, marker error %.2f -> %.2f mm\n",
              fit->report.rms_iod_before, fit->report.rms_iod_after, 1e3 * err_template,
              1e3 * err_fit);
  EXPECT_GE(fit->report.rms_iod_before / fit->report.rms_iod_after, kMinRmsReductionFactor);
  EXPECT_LT(err_fit, err_template);
}

TEST_F(ShapeFitTest, FrontalViewsKeepDepthSane) {
  // Only near-frontal views: depth is unobserved, the regulariser must keep it small.
  constexpr double kMaxFieldM = 0.01;
  const Eigen::Matrix3Xf truth = GroundTruthShape(mesh());
  const auto views = MakeViews(mesh(), truth, 10, 3.0, 1.0, 5);
  absl::StatusOr<ShapeFit> fit = FitShape(mesh(), ToFrames(views));
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_LT(fit->report.rms_iod_after, fit->report.rms_iod_before);
  EXPECT_LT(fit->report.max_field_m, kMaxFieldM);
  EXPECT_LT(std::abs(fit->report.scale.z() - 1.0), 0.1);
}

TEST_F(ShapeFitTest, GarbageFramesAreDroppedOrRefused) {
  auto frames = ToFrames(MakeViews(mesh(), GroundTruthShape(mesh()), 6, 40.0, 1.0, 13));
  FrameLandmarks garbage = frames[0];
  std::mt19937 rng(3);
  std::shuffle(garbage.landmarks_px.begin() + 17, garbage.landmarks_px.end(), rng);
  frames.push_back(garbage);
  absl::StatusOr<ShapeFit> fit = FitShape(mesh(), frames);
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_EQ(fit->report.frames_in, 7);
  EXPECT_EQ(fit->report.frames_used, 6);
  EXPECT_FALSE(fit->frame_used[6]);
  EXPECT_TRUE(fit->frame_used[0]);

  fit = FitShape(mesh(), std::vector<FrameLandmarks>(3, garbage));
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(fit.status().message(), HasSubstr("only 0 of 3 frames fit the template"));
}

TEST_F(ShapeFitTest, CancelStops) {
  const auto views = MakeViews(mesh(), mesh().positions, 5, 30.0, 1.0, 2);
  CancelToken cancel;
  cancel.Cancel();
  absl::StatusOr<ShapeFit> fit = FitShape(mesh(), ToFrames(views), {}, &cancel);
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kCancelled);
}

TEST_F(ShapeFitTest, BadInputSaysWhat) {
  auto frames = ToFrames(MakeViews(mesh(), mesh().positions, 4, 30.0, 1.0, 9));
  absl::StatusOr<ShapeFit> fit =
      FitShape(mesh(), std::vector<FrameLandmarks>(frames.begin(), frames.begin() + 2));
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(fit.status().message(), HasSubstr("needs at least 3 frames, got 2"));

  auto bad = frames;
  bad[2].landmarks_px[5].y() = std::numeric_limits<double>::infinity();
  fit = FitShape(mesh(), bad);
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(fit.status().message(), HasSubstr("frame 2: landmark 5 is not finite"));

  bad = frames;
  bad[1].width = 0;
  bad[1].height = 0;
  fit = FitShape(mesh(), bad);
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(fit.status().message(), HasSubstr("frame 1: image size must be positive"));

  ShapeFitOptions options;
  options.rbf_radius_m = 0;
  fit = FitShape(mesh(), frames, options);
  EXPECT_EQ(fit.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(fit.status().message(), HasSubstr("rbf_radius_m"));
}

}  // namespace
}  // namespace avatar::fit

#include "common/head/landmarks68.h"

#include <cmath>
#include <set>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/head/face_topology.h"
#include "common/head/template_head.h"

namespace avatar::head {
namespace {

using ::testing::HasSubstr;

constexpr double kSymmetryTolM = 1e-4;
constexpr double kFrontalPickTolM = 0.012;

const HeadMesh& Head() {
  static const HeadMesh* mesh = [] {
    auto m = LoadTemplateHead();
    EXPECT_TRUE(m.ok()) << m.status();
    return new HeadMesh(std::move(m).value());
  }();
  return *mesh;
}

double Deg(double d) { return d * 3.14159265358979323846 / 180.0; }

TEST(Landmarks68Test, EveryPointIsOnTheSurface) {
  const HeadMesh& m = Head();
  std::set<std::pair<int, int>> edges;
  for (int t = 0; t < topo::kNumCanonicalTriangles; ++t) {
    for (int k = 0; k < 3; ++k) {
      const int a = m.triangles(k, t), b = m.triangles((k + 1) % 3, t);
      edges.insert({std::min(a, b), std::max(a, b)});
    }
  }
  for (int i = 0; i < kNumLandmarks68; ++i) {
    const SurfacePoint& p = FrontalLandmarks68()[i];
    EXPECT_NEAR(p.weight[0] + p.weight[1] + p.weight[2], 1.f, 1e-6) << i;
    if (p.weight[1] > 0.f) {
      const int a = p.vertex[0], b = p.vertex[1];
      EXPECT_TRUE(edges.count({std::min(a, b), std::max(a, b)})) << "landmark " << i;
    }
  }
}

TEST(Landmarks68Test, MirrorPartnersAreMirrored) {
  auto mk = TemplateMarkers68(Head());
  ASSERT_TRUE(mk.ok()) << mk.status();
  const auto& mirror = MirroredLandmark68();
  for (int i = 0; i < kNumLandmarks68; ++i) {
    EXPECT_EQ(mirror[mirror[i]], i);
    const Eigen::Vector3d& p = (*mk)[i];
    const Eigen::Vector3d& q = (*mk)[mirror[i]];
    EXPECT_NEAR(p.x(), -q.x(), kSymmetryTolM) << i;
    EXPECT_NEAR(p.y(), q.y(), kSymmetryTolM) << i;
    EXPECT_NEAR(p.z(), q.z(), kSymmetryTolM) << i;
  }
}

TEST(Landmarks68Test, LayoutMatchesIbug) {
  auto mk = TemplateMarkers68(Head());
  ASSERT_TRUE(mk.ok());
  const auto& p = *mk;
  for (int i = 0; i < kNumLandmarks68; ++i) EXPECT_GE(p[i].y(), p[8].y()) << "chin lowest " << i;
  for (int i = 1; i <= 8; ++i) EXPECT_LT(p[i].y(), p[i - 1].y()) << "jaw runs down " << i;
  for (int i = 27; i <= 35; ++i) EXPECT_LE(p[i].z(), p[30].z() + 1e-9) << "nose tip front " << i;
  for (int i = 28; i <= 30; ++i) EXPECT_LT(p[i].y(), p[i - 1].y()) << "bridge runs down";
  EXPECT_LT(p[36].x(), p[39].x());
  EXPECT_LT(p[39].x(), 0.0);
  EXPECT_GT(p[42].x(), 0.0);
  EXPECT_LT(p[42].x(), p[45].x());
  EXPECT_GT(p[37].y(), p[41].y());  // upper lid above lower lid
  EXPECT_GT(p[44].y(), p[46].y());
  EXPECT_GT(p[19].y(), p[37].y());  // brow above the eye
  EXPECT_GT(p[24].y(), p[44].y());
  EXPECT_LT(p[48].x(), p[54].x());
  EXPECT_GT(p[51].y(), p[62].y());  // outer upper lip above inner upper lip
  EXPECT_GT(p[62].y(), p[66].y());
  EXPECT_GT(p[66].y(), p[57].y());
  EXPECT_GT(p[33].y(), p[51].y());  // nose base above the mouth
  // Typical adult proportions (metres): inter-ocular outer-corner distance ~9 cm.
  EXPECT_NEAR((p[45] - p[36]).norm(), 0.09, 0.015);
}

TEST(Landmarks68Test, Frontal2DIsTheXYProjection) {
  auto m3 = TemplateMarkers68(Head());
  auto m2 = TemplateFrontal2D(Head());
  ASSERT_TRUE(m2.ok());
  for (int i = 0; i < kNumLandmarks68; ++i) {
    EXPECT_DOUBLE_EQ((*m2)[i].x(), (*m3)[i].x());
    EXPECT_DOUBLE_EQ((*m2)[i].y(), (*m3)[i].y());
  }
}

TEST(Landmarks68Test, FrontalPickStaysOnTheOutline) {
  const HeadMesh& m = Head();
  auto posed = PosedMarkers68(m, m.positions, Eigen::Matrix3d::Identity());
  auto frontal = TemplateMarkers68(m);
  ASSERT_TRUE(posed.ok()) << posed.status();
  for (int k = 0; k <= 16; ++k) {
    EXPECT_LT(((*posed)[k] - (*frontal)[k]).norm(), kFrontalPickTolM) << k;
  }
  for (int k = 17; k < kNumLandmarks68; ++k) EXPECT_EQ((*posed)[k], (*frontal)[k]);
}

TEST(Landmarks68Test, JawContourSlidesOntoTheSilhouetteWhenTurning) {
  const HeadMesh& m = Head();
  auto rows = BuildJawContourRows(m);
  ASSERT_TRUE(rows.ok());
  // +Y rotation turns the nose toward +X: the subject's left side (+X, points 9..16) turns
  // away from the camera and its contour must move forward onto the cheek.
  const Eigen::Matrix3d cam_from_head =
      Eigen::AngleAxisd(Deg(40), Eigen::Vector3d::UnitY()).toRotationMatrix();
  auto posed = PosedMarkers68(m, m.positions, cam_from_head);
  auto frontal = TemplateMarkers68(m);
  ASSERT_TRUE(posed.ok());
  for (int k = 11; k <= 15; ++k) {
    EXPECT_GT((*posed)[k].z(), (*frontal)[k].z() + 0.01) << "far side point " << k;
  }
  for (int k = 1; k <= 5; ++k) {
    EXPECT_LT(((*posed)[k] - (*frontal)[k]).norm(), kFrontalPickTolM) << "near side point " << k;
  }
  // Silhouette property: nothing in a row projects further out than the pick.
  const ProjectFn ortho = [&](const Eigen::Vector3d& p) -> Eigen::Vector2d {
    return (cam_from_head * p).head<2>();
  };
  const auto picks = PickJawContour(*rows, m.positions, ortho);
  for (int k = 0; k <= 16; ++k) {
    const Eigen::Vector2d c = ortho(rows->centre_head);
    const Eigen::Vector2d dir =
        (ortho(rows->centre_head + 0.01 * rows->outward_head[k]) - c).normalized();
    const double best = (ortho(EvalSurfacePoint(m.positions, picks[k])) - c).dot(dir);
    for (int v : rows->rows[k]) {
      EXPECT_LE((ortho(m.positions.col(v).cast<double>()) - c).dot(dir), best + 1e-12);
    }
  }
}

TEST(Landmarks68Test, TooFewVerticesIsInvalidArgument) {
  auto mk = Markers68(Eigen::Matrix3Xf::Zero(3, 10));
  ASSERT_EQ(mk.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(mk.status().message(), HasSubstr("468"));
}

}  // namespace
}  // namespace avatar::head

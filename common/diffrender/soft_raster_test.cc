// Soft rasteriser: vertex gradients against central finite differences, convergence to the
// hard renderer as sigma -> 0, and bad input.
#include "common/diffrender/soft_raster.h"

#include <cmath>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "common/diffrender/seg_objective.h"
#include "common/diffrender/test_scene.h"

namespace avatar::diffrender {
namespace {

using ::testing::HasSubstr;

// |analytic - fd| <= kGradRelTol * max(|analytic|, |fd|, kGradFloorFrac * max |gradient|).
constexpr double kGradRelTol = 0.02;
constexpr double kGradFloorFrac = 0.02;

struct RasterSetup {
  const testing::Scene* scene;
  render::Camera camera;
  Eigen::Matrix3Xd cam_points;
  Eigen::Matrix3Xf colors;
};

RasterSetup MakeSetup(int size, const PoseParams& pose) {
  auto scene = testing::GetScene();
  EXPECT_TRUE(scene.ok()) << scene.status();
  RasterSetup s{*scene, testing::FaceCamera(size), {}, SegTriangleColors((*scene)->mesh)};
  const Eigen::Isometry3d cam_from_head = s.camera.cam_from_world * WorldFromHead(pose);
  s.cam_points = cam_from_head * s.scene->rig.neutral.cast<double>();
  return s;
}

double WeightedSum(const render::ImageF& img, const render::ImageF& r) {
  double sum = 0;
  for (size_t i = 0; i < img.data.size(); ++i) sum += static_cast<double>(img.data[i]) * r.data[i];
  return sum;
}

TEST(SoftRasterTest, VertexGradientsMatchFiniteDifferences) {
  RasterSetup s = MakeSetup(64, PoseFromDegrees(-5, 25, 3));
  SoftRasterOptions opt;
  opt.sigma_px = 0.7;
  render::ImageF r(64, 64, 3);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> uni(-1.f, 1.f);
  for (float& v : r.data) v = uni(rng);

  SoftRasterizer raster;
  render::ImageF img;
  ASSERT_TRUE(raster.Forward(s.cam_points, s.scene->mesh.triangles, s.colors, s.camera, opt, &img).ok());
  Eigen::Matrix3Xd grad, grad_screen;
  ASSERT_TRUE(raster.Backward(r, &grad, &grad_screen).ok());
  EXPECT_GT(raster.last_pair_count(), 0);

  // Classify vertices: silhouette = touches both a front and a back face.
  const int V = s.cam_points.cols();
  std::vector<int> front(V, 0), back(V, 0);
  const auto& tris = s.scene->mesh.triangles;
  for (int f = 0; f < tris.cols(); ++f) {
    const Eigen::Vector3d a = s.cam_points.col(tris(0, f)), b = s.cam_points.col(tris(1, f)),
                          c = s.cam_points.col(tris(2, f));
    const bool is_front = a.dot(b.cross(c)) < 0;
    for (int k = 0; k < 3; ++k) (is_front ? front : back)[tris(k, f)]++;
  }
  int interior = -1, silhouette = -1;
  for (int v = 0; v < V; ++v) {
    const double n = grad.col(v).norm();
    if (front[v] > 0 && back[v] == 0 && (interior < 0 || n > grad.col(interior).norm())) interior = v;
    if (front[v] > 0 && back[v] > 0 && (silhouette < 0 || n > grad.col(silhouette).norm())) {
      silhouette = v;
    }
  }
  ASSERT_GE(interior, 0);
  ASSERT_GE(silhouette, 0);
  // Plus two lip-contour vertices with a non-zero gradient (MediaPipe 13: upper inner lip,
  // 61: mouth corner).
  const std::vector<int> vertices = {interior, silhouette, 13, 61};
  const double floor = kGradFloorFrac * grad.cwiseAbs().maxCoeff();
  // ~0.001 px: the compositing has kinks (clamped ramps), so the image is piecewise smooth.
  constexpr double kStepM = 2e-6;
  for (int v : vertices) {
    for (int k = 0; k < 3; ++k) {
      Eigen::Matrix3Xd p = s.cam_points;
      p(k, v) += kStepM;
      ASSERT_TRUE(raster.Forward(p, tris, s.colors, s.camera, opt, &img).ok());
      const double lp = WeightedSum(img, r);
      p(k, v) -= 2 * kStepM;
      ASSERT_TRUE(raster.Forward(p, tris, s.colors, s.camera, opt, &img).ok());
      const double lm = WeightedSum(img, r);
      const double fd = (lp - lm) / (2 * kStepM);
      const double an = grad(k, v);
      EXPECT_LE(std::abs(an - fd), kGradRelTol * std::max({std::abs(an), std::abs(fd), floor}))
          << "vertex " << v << " coord " << k << " analytic " << an << " fd " << fd;
    }
  }
}

// Mean absolute difference per channel between soft (sigma -> 0) and hard (1 sample/pixel).
TEST(SoftRasterTest, SmallSigmaConvergesToHardRenderer) {
  constexpr double kMaxMeanAbsDiff = 0.01;
  const PoseParams pose = PoseFromDegrees(-5, 20, 0);
  Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  w[rig::kJawOpen] = 0.4f;
  RasterSetup s = MakeSetup(128, pose);
  Eigen::Matrix3Xd shape;
  auto hard = testing::HardSegRender(*s.scene, s.camera, pose, w, 1);
  ASSERT_TRUE(hard.ok()) << hard.status();
  auto obj = SegObjective::Create(s.scene->rig, s.scene->mesh, s.camera);
  ASSERT_TRUE(obj.ok());
  ASSERT_TRUE((*obj)->EvaluateShape(w, &shape).ok());
  const Eigen::Matrix3Xd cam = (s.camera.cam_from_world * WorldFromHead(pose)) * shape;
  SoftRasterizer raster;
  double previous = 1e9;
  for (double sigma : {0.5, 0.1, 0.02}) {
    SoftRasterOptions opt;
    opt.sigma_px = sigma;
    opt.depth_softness_m = 1e-5;
    render::ImageF img;
    ASSERT_TRUE(raster.Forward(cam, s.scene->mesh.triangles, s.colors, s.camera, opt, &img).ok());
    double diff = 0;
    for (size_t i = 0; i < img.data.size(); ++i) diff += std::abs(img.data[i] - hard->data[i]);
    diff /= img.data.size();
    std::printf("sigma %.2f px: mean |soft - hard| = %.5f\n", sigma, diff);
    EXPECT_LT(diff, previous);
    previous = diff;
  }
  EXPECT_LT(previous, kMaxMeanAbsDiff);
}

TEST(SoftRasterTest, BadInput) {
  RasterSetup s = MakeSetup(32, PoseFromDegrees(0, 0, 0));
  SoftRasterizer raster;
  render::ImageF img;
  const auto& tris = s.scene->mesh.triangles;
  SoftRasterOptions opt;
  opt.sigma_px = 0;
  absl::Status st = raster.Forward(s.cam_points, tris, s.colors, s.camera, opt, &img);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("sigma_px"));

  Eigen::Matrix3Xd d;
  st = raster.Backward(img, &d);
  EXPECT_EQ(st.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(st.message(), HasSubstr("Forward"));

  Eigen::Matrix3Xd nan_points = s.cam_points;
  nan_points(1, 5) = std::nan("");
  st = raster.Forward(nan_points, tris, s.colors, s.camera, {}, &img);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("NaN"));

  st = raster.Forward(s.cam_points, tris, s.colors.leftCols(10), s.camera, {}, &img);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("triangle colours"));

  ASSERT_TRUE(raster.Forward(s.cam_points, tris, s.colors, s.camera, {}, &img).ok());
  render::ImageF wrong(16, 32, 3);
  st = raster.Backward(wrong, &d);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("must be 32x32x3"));
}

}  // namespace
}  // namespace avatar::diffrender

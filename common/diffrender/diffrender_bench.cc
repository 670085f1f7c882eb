// Benchmarks: soft-raster forward and forward+backward of the real head at 64² and 128²,
// and one full per-frame inverse-rendering solve at 128² (default options).
#include <benchmark/benchmark.h>

#include "common/diffrender/inverse_render.h"
#include "common/diffrender/seg_objective.h"
#include "common/diffrender/test_scene.h"

namespace avatar::diffrender {
namespace {

Eigen::VectorXf Expression() {
  Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  w[rig::kJawOpen] = 0.4f;
  w[rig::kMouthSmileLeft] = 0.5f;
  return w;
}

void BM_SoftRaster(benchmark::State& state) {
  const int size = static_cast<int>(state.range(0));
  const bool backward = state.range(1) != 0;
  const testing::Scene* scene = *testing::GetScene();
  const render::Camera cam = testing::FaceCamera(size);
  auto obj = SegObjective::Create(scene->rig, scene->mesh, cam);
  Eigen::Matrix3Xd shape;
  (void)(*obj)->EvaluateShape(Expression(), &shape);
  const Eigen::Matrix3Xd pts = (cam.cam_from_world * WorldFromHead(PoseFromDegrees(-5, 20, 0))) * shape;
  const Eigen::Matrix3Xf colors = SegTriangleColors(scene->mesh);
  SoftRasterizer raster;
  render::ImageF img, grad(size, size, 3, 0.01f);
  Eigen::Matrix3Xd d;
  for (auto _ : state) {
    if (!raster.Forward(pts, scene->mesh.triangles, colors, cam, {}, &img).ok()) state.SkipWithError("forward");
    if (backward && !raster.Backward(grad, &d).ok()) state.SkipWithError("backward");
  }
  state.counters["pairs"] = static_cast<double>(raster.last_pair_count());
}
BENCHMARK(BM_SoftRaster)->Args({64, 0})->Args({64, 1})->Args({128, 0})->Args({128, 1})
    ->Unit(benchmark::kMillisecond);

void BM_SolveFrame128(benchmark::State& state) {
  const testing::Scene* scene = *testing::GetScene();
  const render::Camera cam = testing::FaceCamera(128);
  auto target = testing::HardSegRender(*scene, cam, PoseFromDegrees(-5, 20, 0), Expression(), 4);
  auto solver = InverseRenderer::Create(scene->rig, scene->mesh, cam);
  int iterations = 0;
  for (auto _ : state) {
    auto r = (*solver)->Solve(*target, nullptr, PoseParams::Zero(), {});
    if (!r.ok()) state.SkipWithError("solve");
    iterations = r->iterations;
  }
  state.counters["gradient_evals"] = iterations;
}
BENCHMARK(BM_SolveFrame128)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace avatar::diffrender

BENCHMARK_MAIN();

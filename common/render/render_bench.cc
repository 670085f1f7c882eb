// Renders/s of the template head (common/head) and of a head-sized UV sphere (~2.6k
// vertices / 5k triangles) with every output enabled, 68 landmarks and 2x2 supersampling.
// Run: render_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include "common/head/template_head.h"
#include "common/render/primitives.h"
#include "common/render/renderer.h"
#include "common/objstore/memory_object_store.h"
#include "common/render/turntable.h"
#include "common/render/turntable_dataset.h"

namespace avatar::render {
namespace {

void BM_RenderSphere(benchmark::State& state) {
  const int size = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const RenderMesh mesh = MakeSphere(0.1f, 36, 72);
  // Fills about 60% of the image, like a head crop.
  const Camera cam = Camera::FromFov(size, size, 20,
                                     LookAt({0.1, 0.05, 0.7}, {0, 0, 0}, {0, 1, 0}));
  Texture tex;
  tex.width = tex.height = 256;
  tex.rgb.assign(256 * 256 * 3, 0.5f);
  for (size_t i = 0; i < tex.rgb.size(); i += 7) tex.rgb[i] = 0.9f;
  const std::vector<Eigen::Vector3f> colors = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 0}};
  std::vector<SurfacePoint> landmarks(68);
  for (int i = 0; i < 68; ++i) {
    landmarks[i].triangle = i * 37;
    landmarks[i].barycentric = Eigen::Vector3f(0.2f, 0.3f, 0.5f);
  }
  RenderOptions opt;
  opt.supersampling = 2;
  opt.num_threads = threads;
  Renderer renderer;
  RenderOutputs out;
  for (auto _ : state) {
    absl::Status s = renderer.Render(mesh, cam, &tex, &colors, opt, landmarks, &out);
    if (!s.ok()) state.SkipWithError(s.ToString().c_str());
    benchmark::DoNotOptimize(out.color.data.data());
  }
  state.counters["renders_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["triangles"] = mesh.num_triangles();
}
BENCHMARK(BM_RenderSphere)
    ->ArgNames({"size", "threads"})
    ->Args({128, 1})
    ->Args({128, 2})
    ->Args({512, 1})
    ->Args({512, 2})
    ->UseRealTime()
    ->Unit(benchmark::kMicrosecond);

// The template head framed as in the turntable, turned 30 degrees.
void BM_RenderHead(benchmark::State& state) {
  const int size = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  auto head = head::LoadTemplateHead();
  if (!head.ok()) {
    state.SkipWithError(head.status().ToString().c_str());
    return;
  }
  auto scene = HeadTurntableScene(*head);
  if (!scene.ok()) {
    state.SkipWithError(scene.status().ToString().c_str());
    return;
  }
  TurntableOptions to;
  to.resolution = size;
  const Camera cam = TurntableCamera(*scene, to, TurntableView{30, 10});
  auto landmarks = scene->landmarks_for_view(cam);
  Texture tex;
  tex.width = tex.height = 256;
  tex.rgb.assign(256 * 256 * 3, 0.5f);
  for (size_t i = 0; i < tex.rgb.size(); i += 7) tex.rgb[i] = 0.9f;
  RenderOptions opt;
  opt.supersampling = 2;
  opt.num_threads = threads;
  Renderer renderer;
  RenderOutputs out;
  for (auto _ : state) {
    absl::Status s = renderer.Render(scene->mesh, cam, &tex, &scene->region_colors, opt,
                                     *landmarks, &out);
    if (!s.ok()) state.SkipWithError(s.ToString().c_str());
    benchmark::DoNotOptimize(out.color.data.data());
  }
  state.counters["renders_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["triangles"] = scene->mesh.num_triangles();
  state.counters["vertices"] = scene->mesh.num_vertices();
}
BENCHMARK(BM_RenderHead)
    ->ArgNames({"size", "threads"})
    ->Args({128, 1})
    ->Args({128, 2})
    ->Args({512, 1})
    ->Args({512, 2})
    ->UseRealTime()
    ->Unit(benchmark::kMicrosecond);

// A default turntable (200 views, 128^2) rendered and stored as PNGs + manifest.
void BM_TurntableToMemoryStore(benchmark::State& state) {
  auto head = head::LoadTemplateHead();
  if (!head.ok()) {
    state.SkipWithError(head.status().ToString().c_str());
    return;
  }
  auto scene = HeadTurntableScene(*head);
  if (!scene.ok()) {
    state.SkipWithError(scene.status().ToString().c_str());
    return;
  }
  TurntableOptions to;
  to.render.num_threads = static_cast<int>(state.range(0));
  for (auto _ : state) {
    std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
    auto info = WriteTurntableDataset(*scene, to, store.get(), "bench/turntable");
    if (!info.ok()) state.SkipWithError(info.status().ToString().c_str());
  }
  state.counters["views"] = to.count;
}
BENCHMARK(BM_TurntableToMemoryStore)
    ->ArgNames({"threads"})
    ->Arg(2)
    ->Iterations(2)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace avatar::render

BENCHMARK_MAIN();

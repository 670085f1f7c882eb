// Benchmarks: GatherTexture at 1024^2 from 20 template-head views of 128^2 and 256^2,
// AddView of one 256^2 view, PullPushFill at 1024^2.
//   texture_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <cstdlib>
#include <map>
#include <memory>

#include <benchmark/benchmark.h>
#include <opencv2/core.hpp>

#include "common/head/template_head.h"
#include "common/texture/charts.h"
#include "common/texture/gather.h"
#include "common/texture/photon_map.h"
#include "common/texture/pull_push.h"
#include "common/texture/texture_testing.h"

namespace avatar::texture {
namespace {

constexpr int kTextureSize = 1024;

struct Fixture {
  head::HeadMesh head;
  cv::Mat texel_chart;
  std::map<int, std::vector<testing::SyntheticView>> views;  // by resolution
  std::map<int, PhotonMap> photons;
};

Fixture& Get() {
  static Fixture* f = [] {
    auto* fx = new Fixture;
    auto head = head::LoadTemplateHead();
    if (!head.ok()) std::abort();
    fx->head = *std::move(head);
    auto charts = ChartOfTriangle(fx->head);
    auto tc = RasterizeCharts(fx->head.uvs, fx->head.triangles, *charts, kTextureSize);
    if (!tc.ok()) std::abort();
    fx->texel_chart = *tc;
    const render::Texture tex = testing::ProceduralTexture(512);
    for (int res : {128, 256}) {
      testing::SyntheticViewOptions o;
      o.resolution = res;
      auto v = testing::RenderSyntheticViews(fx->head, tex, o);
      if (!v.ok()) std::abort();
      PhotonMapBuilder b;
      for (const auto& view : *v) {
        if (!b.AddView(view.color, view.uv, view.valid, view.chart).ok()) std::abort();
      }
      fx->photons[res] = b.Release();
      fx->views[res] = *std::move(v);
    }
    return fx;
  }();
  return *f;
}

void BM_GatherTexture(benchmark::State& state) {
  Fixture& f = Get();
  const PhotonMap& photons = f.photons[static_cast<int>(state.range(0))];
  GatherOptions o;
  o.size = kTextureSize;
  o.num_threads = static_cast<int>(state.range(1));
  for (auto _ : state) {
    auto est = GatherTexture(photons, f.texel_chart, o);
    if (!est.ok()) state.SkipWithError("gather failed");
    benchmark::DoNotOptimize(est);
  }
  state.counters["photons"] = static_cast<double>(photons.size());
}
BENCHMARK(BM_GatherTexture)->ArgNames({"view_px", "threads"})->Args({128, 1})->Args({128, 2})
    ->Args({256, 1})->Args({256, 2})->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_AddView(benchmark::State& state) {
  const testing::SyntheticView& v = Get().views[256][10];
  for (auto _ : state) {
    PhotonMapBuilder b;
    auto n = b.AddView(v.color, v.uv, v.valid, v.chart);
    if (!n.ok()) state.SkipWithError("AddView failed");
    benchmark::DoNotOptimize(n);
  }
}
BENCHMARK(BM_AddView)->Unit(benchmark::kMicrosecond);

void BM_PullPushFill(benchmark::State& state) {
  Fixture& f = Get();
  GatherOptions o;
  o.size = kTextureSize;
  auto est = GatherTexture(f.photons[256], f.texel_chart, o);
  if (!est.ok()) std::abort();
  for (auto _ : state) {
    auto filled = PullPushFill(est->color, est->confidence);
    if (!filled.ok()) state.SkipWithError("fill failed");
    benchmark::DoNotOptimize(filled);
  }
}
BENCHMARK(BM_PullPushFill)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace avatar::texture

BENCHMARK_MAIN();

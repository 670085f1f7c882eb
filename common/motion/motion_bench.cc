// Random-set render throughput (METHOD.md §7): samples/s of PosedHeadRenderer at 128²
// (rig evaluation, scene + landmarks, T_seg render), and of the whole set writer into a
// memory ObjectStore (adds PNG encoding and the manifest).
#include <memory>
#include <vector>

#include <benchmark/benchmark.h>

#include "common/head/template_head.h"
#include "common/motion/random_rig_set.h"
#include "common/motion/segset_dataset.h"
#include "common/objstore/memory_object_store.h"

namespace avatar::motion {
namespace {

struct Fixture {
  head::HeadMesh head;
  rig::Rig rig;
};
const Fixture& F() {
  static const Fixture* f = [] {
    auto mesh = head::LoadTemplateHead();
    if (!mesh.ok()) std::abort();
    auto r = rig::BuildArkitRig(*mesh);
    if (!r.ok()) std::abort();
    return new Fixture{*std::move(mesh), *std::move(r)};
  }();
  return *f;
}

void BM_RenderRandomSample(benchmark::State& state) {
  const int res = static_cast<int>(state.range(0));
  RandomRigSetOptions o;
  o.count = 256;
  o.resolution = res;
  auto params = SampleRigParameters(o);
  auto renderer = PosedHeadRenderer::Create(F().head, F().rig, res, o.fov_x_deg, o.fill);
  if (!params.ok() || !renderer.ok()) {
    state.SkipWithError("setup failed");
    return;
  }
  SegSample out;
  size_t i = 0;
  for (auto _ : state) {
    auto s = (*renderer)->Render((*params)[i++ % params->size()], o.render, &out);
    if (!s.ok()) state.SkipWithError(std::string(s.message()).c_str());
    benchmark::DoNotOptimize(out.labels.data.data());
  }
  state.counters["samples_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RenderRandomSample)->Arg(128)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_WriteRandomRigSet(benchmark::State& state) {
  RandomRigSetOptions o;
  o.count = 32;
  o.resolution = 128;
  for (auto _ : state) {
    std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
    auto info = WriteRandomRigSet(F().head, F().rig, o, store.get(), "bench/set");
    if (!info.ok()) state.SkipWithError(std::string(info.status().message()).c_str());
  }
  state.counters["samples_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * o.count, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_WriteRandomRigSet)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace avatar::motion
BENCHMARK_MAIN();

// Rig evaluation throughput: S(w) per second for single calls and batches of random sparse
// weight vectors (about a third of the controls active, as in the random training set).
#include <random>

#include <benchmark/benchmark.h>

#include "common/head/template_head.h"
#include "common/rig/rig.h"

namespace avatar::rig {
namespace {

const Rig& TheRig() {
  static const Rig* rig = [] {
    auto mesh = head::LoadTemplateHead();
    if (!mesh.ok()) { fprintf(stderr, "%s\n", mesh.status().ToString().c_str()); std::abort(); }
    auto r = BuildArkitRig(*mesh);
    if (!r.ok()) { fprintf(stderr, "%s\n", r.status().ToString().c_str()); std::abort(); }
    return new Rig(std::move(r).value());
  }();
  return *rig;
}

Eigen::MatrixXf RandomWeights(int batch) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  Eigen::MatrixXf w(kNumArkitShapes, batch);
  for (int i = 0; i < w.size(); ++i) w.data()[i] = u(rng) < 0.33f ? u(rng) : 0.f;
  return w;
}

void BM_EvaluateRig(benchmark::State& state) {
  const Rig& rig = TheRig();
  const Eigen::MatrixXf w = RandomWeights(64);
  Eigen::Matrix3Xf out;
  int i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(EvaluateRig(rig, w.col(i++ % 64), &out));
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["vertices"] = rig.num_vertices();
}
BENCHMARK(BM_EvaluateRig);

void BM_EvaluateRigBatch(benchmark::State& state) {
  const Rig& rig = TheRig();
  const int batch = static_cast<int>(state.range(0));
  const Eigen::MatrixXf w = RandomWeights(batch);
  Eigen::MatrixXf out;
  for (auto _ : state) {
    benchmark::DoNotOptimize(EvaluateRigBatch(rig, w, &out));
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);  // items = evaluations
}
BENCHMARK(BM_EvaluateRigBatch)->Arg(16)->Arg(64)->Arg(256);

}  // namespace
}  // namespace avatar::rig

BENCHMARK_MAIN();

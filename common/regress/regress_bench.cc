// Regressor speed: Predict per frame at batch 1 and 64 (512-d embeddings, default widths) and
// the time of one training step of each stage (default widths and batch size).
#include <benchmark/benchmark.h>

#include <memory>

#include "common/regress/regressor.h"
#include "common/regress/toy_problem.h"

namespace avatar::regress {
namespace {

constexpr int kDim = 512;

struct Data {
  Embeddings syn_e, real_e;
  std::vector<SyntheticExample> syn, real_truth;
  std::vector<RealExample> real;
};

const Data& BenchData() {
  static const Data* d = [] {
    auto* out = new Data;
    toy::ToyProblem problem(kDim);
    problem.Draw(2000, toy::Sampling(), &out->syn_e, &out->syn);
    problem.Draw(2000, toy::Sampling(), &out->real_e, &out->real_truth);
    for (const SyntheticExample& s : out->real_truth) out->real.push_back({s.landmarks});
    return out;
  }();
  return *d;
}

RegressorOptions Options(int threads, int steps) {
  RegressorOptions o;  // default widths and batch size
  o.stage1_steps = o.stage2_steps = o.stage3_steps = steps;
  o.num_threads = threads;
  return o;
}

// Weights do not change inference cost, so a briefly trained model is enough.
const Regressor& Model(int threads) {
  static std::unique_ptr<Regressor> models[3];
  if (!models[threads]) {
    const Data& d = BenchData();
    models[threads] =
        std::move(Regressor::Train(d.syn_e, d.syn, d.real_e, d.real, Options(threads, 5)).value());
  }
  return *models[threads];
}

// Args: batch, threads. Time is per Predict call; items_per_second is frames/s.
void BM_Predict(benchmark::State& state) {
  const int batch = static_cast<int>(state.range(0));
  const Regressor& model = Model(static_cast<int>(state.range(1)));
  const Embeddings e = BenchData().syn_e.topRows(batch);
  for (auto _ : state) {
    auto p = model.Predict(e);
    if (!p.ok()) state.SkipWithError("Predict failed");
    benchmark::DoNotOptimize(p);
  }
  state.SetItemsProcessed(state.iterations() * batch);  // frames/s
}
BENCHMARK(BM_Predict)->Args({1, 1})->Args({64, 1})->Args({1, 2})->Args({64, 2})
    ->Unit(benchmark::kMicrosecond)->UseRealTime();

// Arg: threads. One full training of 100 steps per stage; counters: ms per step per stage.
void BM_TrainStep(benchmark::State& state) {
  const Data& d = BenchData();
  constexpr int kSteps = 100;
  double s1 = 0, s2 = 0, s3 = 0;
  for (auto _ : state) {
    auto r = Regressor::Train(d.syn_e, d.syn, d.real_e, d.real,
                              Options(static_cast<int>(state.range(0)), kSteps));
    if (!r.ok()) {
      state.SkipWithError("Train failed");
      break;
    }
    s1 += (*r)->report().stage1_seconds;
    s2 += (*r)->report().stage2_seconds;
    s3 += (*r)->report().stage3_seconds;
  }
  const double n = static_cast<double>(state.iterations()) * kSteps / 1e3;
  state.counters["stage1_ms_per_step"] = s1 / n;
  state.counters["stage2_ms_per_step"] = s2 / n;
  state.counters["stage3_ms_per_step"] = s3 / n;
}
BENCHMARK(BM_TrainStep)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(2)
    ->UseRealTime();

}  // namespace
}  // namespace avatar::regress

BENCHMARK_MAIN();

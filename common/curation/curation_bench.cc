// Tree build time and query latency for 1k / 10k / 100k random feature sets
// (pose 2-d, lighting 36-d, expression 84-d; k = (9, 3)).
#include <random>

#include "benchmark/benchmark.h"
#include "common/curation/hierarchical_tree.h"

namespace avatar::curation {
namespace {

TreeInput RandomInput(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> pitch(-20, 20), yaw(-60, 60), u(0, 1);
  std::normal_distribution<float> g(0, 2);
  TreeInput in;
  in.level_names = {"pose", "lighting", "expression"};
  in.levels = {Eigen::MatrixXf(2, n), Eigen::MatrixXf(36, n), Eigen::MatrixXf(84, n)};
  for (int i = 0; i < n; ++i) {
    in.ids.push_back(std::to_string(i));
    in.levels[0].col(i) << pitch(rng), yaw(rng);
    for (int j = 0; j < 36; ++j) in.levels[1](j, i) = u(rng);
    for (int j = 0; j < 84; ++j) in.levels[2](j, i) = g(rng);
  }
  return in;
}

void BM_Build(benchmark::State& state) {
  const TreeInput in = RandomInput(static_cast<int>(state.range(0)), 1);
  for (auto _ : state) {
    absl::StatusOr<HierarchicalTree> t = HierarchicalTree::Build(in, TreeOptions{});
    benchmark::DoNotOptimize(t);
  }
}
BENCHMARK(BM_Build)->Arg(1000)->Arg(10000)->Arg(100000)->Unit(benchmark::kMillisecond);

// Query (q = (1, 3, 5): best pose cluster, every lighting cluster, 5 per leaf) and the
// turntable form (2, 3, 4) with pose+expression leaf ranking.
void BM_Query(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const bool turntable = state.range(1) != 0;
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(RandomInput(n, 1), TreeOptions{});
  const TreeInput queries = RandomInput(256, 2);
  QueryOptions q;
  q.counts = turntable ? std::vector<int>{2, 3, 4} : std::vector<int>{1, 3, 5};
  if (turntable) q.leaf_weights = {1.0f, 0.0f, 1.0f};
  int i = 0;
  for (auto _ : state) {
    const int j = i++ & 255;
    auto m = tree->Query({queries.levels[0].col(j), queries.levels[1].col(j), queries.levels[2].col(j)}, q);
    benchmark::DoNotOptimize(m);
  }
}
BENCHMARK(BM_Query)->ArgsProduct({{1000, 10000, 100000}, {0, 1}})->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace avatar::curation

BENCHMARK_MAIN();

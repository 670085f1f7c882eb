// WinogradConv3x3 on the 128² decoder's 3x3 layers, batch 32: each iteration runs the layer
// once on each of two std::threads on one torch thread each, as the regressor chain's two
// streams do on two cores, so its time is one stream's latency for the layer. The
// same layers' int8 times come from oneDNN's own log of the chain
// (DNNL_VERBOSE=1 regress_chain_bench --benchmark_filter='BM_Chain/128/32/1/3/2/'), see
// docs/PERFORMANCE.md, session 19.
//   winograd_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <thread>
#include <vector>

#include "common/deepfake/winograd.h"

namespace avatar::deepfake {
namespace {

// Args: input channels, output channels, side.
void BM_Winograd(benchmark::State& state) {
  const int c = static_cast<int>(state.range(0)), oc = static_cast<int>(state.range(1));
  const int side = static_cast<int>(state.range(2));
  constexpr int kStreams = 2;
  torch::NoGradGuard no_grad;
  torch::manual_seed(1);
  const torch::nn::Conv2d conv(torch::nn::Conv2dOptions(c, oc, 3).padding(1));
  const WinogradConv3x3 w(*conv);
  std::vector<torch::Tensor> x;
  for (int s = 0; s < kStreams; ++s) {
    x.push_back(torch::randn({32, c, side, side}).contiguous(torch::MemoryFormat::ChannelsLast));
  }
  for (auto _ : state) {
    std::vector<std::thread> streams;
    for (int s = 0; s < kStreams; ++s) {
      streams.emplace_back([&, s] {
        torch::NoGradGuard no_grad_here;
        at::set_num_threads(1);
        torch::Tensor y = w.Forward(x[s], 0.1);
        benchmark::DoNotOptimize(y.data_ptr());
      });
    }
    for (std::thread& t : streams) t.join();
  }
  // The direct convolution's FLOPs over both streams, per second of wall time.
  const double flops = 2.0 * c * oc * 9 * side * side * 32 * kStreams;
  state.counters["direct_GFLOPs"] = benchmark::Counter(flops / 1e9 * state.iterations(),
                                                       benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Winograd)
    ->Args({256, 1024, 4})
    ->Args({256, 256, 8})
    ->Args({256, 1024, 8})
    ->Args({256, 256, 16})
    ->Args({256, 512, 16})
    ->Args({128, 128, 32})
    ->Args({128, 256, 32})
    ->Args({64, 64, 64})
    ->Args({64, 128, 64})
    ->Args({32, 32, 128})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace avatar::deepfake

BENCHMARK_MAIN();

// deepfake_bench: training it/s (the real Trainer::Step, same setup as bench_train.py),
// fp32 matmul peak (torch::mm 2048^2), model FLOP utilisation, and inference latency
// (encode + decode per image). Prints one "key value" summary line per measurement.
//   deepfake_bench --mode=train|infer|peak|all --resolution=64 --batch=16 --steps=10
//                  --repeats=3 --threads=2 [--encoder_width=32 --decoder_width=32 ...]
//                  [--torch_cpu_cache=1] (0: libtorch's default allocator, the baseline)
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <map>
#include <string>
#include <vector>

#include "common/deepfake/model.h"
#include "common/deepfake/trainer.h"
#include "common/util/torch_cpu_cache.h"

namespace avatar::deepfake {
namespace {

using Clock = std::chrono::steady_clock;

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

std::string Join(const std::vector<double>& v) {
  std::string s;
  for (double x : v) s += (s.empty() ? "" : ",") + std::to_string(x);
  return s;
}

std::map<std::string, std::string> ParseFlags(int argc, char** argv) {
  std::map<std::string, std::string> f;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a.rfind("--", 0) != 0) continue;
    const size_t eq = a.find('=');
    f[a.substr(2, eq == std::string::npos ? std::string::npos : eq - 2)] =
        eq == std::string::npos ? "1" : a.substr(eq + 1);
  }
  return f;
}

int Int(const std::map<std::string, std::string>& f, const std::string& k, int def) {
  auto it = f.find(k);
  return it == f.end() ? def : std::atoi(it->second.c_str());
}

double PeakMatmulGflops(int threads, int repeats) {
  at::set_num_threads(threads);
  torch::manual_seed(0);
  const torch::Tensor a = torch::randn({2048, 2048}), b = torch::randn({2048, 2048});
  torch::mm(a, b);
  std::vector<double> g;
  for (int i = 0; i < std::max(5, repeats); ++i) {
    const auto t0 = Clock::now();
    torch::Tensor c = torch::mm(a, b);
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    g.push_back(2.0 * 2048 * 2048 * 2048 / s / 1e9);
  }
  std::sort(g.begin(), g.end());
  std::printf("peak fp32 mm 2048^2 threads=%d GFLOP/s median=%.1f max=%.1f\n", threads,
              Median(g), g.back());
  return Median(g);
}

TrainOptions OptionsFrom(const std::map<std::string, std::string>& f) {
  TrainOptions o;
  o.model.resolution = Int(f, "resolution", 64);
  o.model.encoder_width = Int(f, "encoder_width", o.model.encoder_width);
  o.model.decoder_width = Int(f, "decoder_width", o.model.decoder_width);
  o.model.max_channels = Int(f, "max_channels", o.model.max_channels);
  o.model.latent_dim = Int(f, "latent_dim", o.model.latent_dim);
  o.model.bottleneck_max = Int(f, "bottleneck_max", o.model.bottleneck_max);
  o.model.image_disc_width = Int(f, "disc_width", o.model.image_disc_width);
  o.model.latent_disc_hidden = Int(f, "latent_disc_hidden", o.model.latent_disc_hidden);
  o.model.decoder_res_blocks = Int(f, "no_res_blocks", 0) == 0;
  o.batch_size = Int(f, "batch", 16);
  o.num_threads = Int(f, "threads", 2);
  o.loss.gan_warmup_steps = Int(f, "warmup_steps", 2);
  o.max_steps = 1 << 30;
  o.checkpoint_every = 0;
  o.preview_every = 0;
  return o;
}

// Random uint8 images, 64 per side, as bench_train.py uses.
TrainingData RandomData(int res) {
  TrainingData d;
  cv::RNG rng(1);
  for (int i = 0; i < 64; ++i) {
    cv::Mat a(res, res, CV_8UC3), b(res, res, CV_8UC3);
    rng.fill(a, cv::RNG::UNIFORM, 0, 256);
    rng.fill(b, cv::RNG::UNIFORM, 0, 256);
    d.a.push_back(a);
    d.b.push_back(b);
  }
  return d;
}

int Train(const std::map<std::string, std::string>& f, double peak_gflops) {
  const TrainOptions o = OptionsFrom(f);
  const int steps = Int(f, "steps", 10), repeats = Int(f, "repeats", 3);
  auto trainer = Trainer::Create(o, RandomData(o.model.resolution));
  if (!trainer.ok()) {
    std::fprintf(stderr, "%s\n", trainer.status().ToString().c_str());
    return 1;
  }
  for (int64_t i = 0; i <= o.loss.gan_warmup_steps; ++i) {  // same warm-up as the Python
    if (!(*trainer)->Step().ok()) return 1;
  }
  std::vector<double> rates, cpu_rates;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = Clock::now();
    const std::clock_t c0 = std::clock();  // process CPU time, all threads
    for (int i = 0; i < steps; ++i) {
      absl::StatusOr<TrainLosses> l = (*trainer)->Step();
      if (!l.ok()) {
        std::fprintf(stderr, "%s\n", l.status().ToString().c_str());
        return 1;
      }
    }
    rates.push_back(steps / std::chrono::duration<double>(Clock::now() - t0).count());
    cpu_rates.push_back(steps / (static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC));
  }
  const double rate = Median(rates);
  const double gflop = TrainingStepFlops(o, true) / 1e9;
  // Steps per CPU-second (all threads) is robust to other load on a shared machine.
  std::printf("cpp res=%d batch=%d threads=%d it/s median=%.4f runs=%s it/cpu_s=%.4f\n",
              o.model.resolution, o.batch_size, o.num_threads, rate, Join(rates).c_str(),
              Median(cpu_rates));
  std::printf("flops res=%d GFLOP/step=%.2f achieved GFLOP/s=%.1f", o.model.resolution, gflop,
              gflop * rate);
  if (peak_gflops > 0) std::printf(" MFU=%.3f", gflop * rate / peak_gflops);
  std::printf("\n");
  return 0;
}

int Infer(const std::map<std::string, std::string>& f) {
  const TrainOptions o = OptionsFrom(f);
  const int repeats = std::max(3, Int(f, "repeats", 3));
  const int batch = Int(f, "infer_batch", 16);
  auto trainer = Trainer::Create(o, RandomData(o.model.resolution));
  if (!trainer.ok()) return 1;
  auto model = DeepfakeModel::FromBytes(*(*trainer)->ExportModel(), o.num_threads);
  if (!model.ok()) return 1;
  const TrainingData d = RandomData(o.model.resolution);
  const std::vector<cv::Mat> images(d.a.begin(), d.a.begin() + batch);
  const std::vector<cv::Mat> one(d.a.begin(), d.a.begin() + 1);
  for (int b : {1, batch}) {
    const std::vector<cv::Mat>& in = b == 1 ? one : images;
    (void)(*model)->SwapToA(in, b);  // warm-up
    std::vector<double> ms;
    for (int r = 0; r < repeats; ++r) {
      const auto t0 = Clock::now();
      if (!(*model)->SwapToA(in, b).ok()) return 1;
      ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count() /
                   in.size());
    }
    std::printf("infer res=%d batch=%d threads=%d encode+decode ms/image median=%.2f runs=%s "
                "(GFLOP/image=%.3f)\n",
                o.model.resolution, b, o.num_threads, Median(ms), Join(ms).c_str(),
                EncodeDecodeFlops(o.model) / 1e9);
  }
  return 0;
}

}  // namespace
}  // namespace avatar::deepfake

int main(int argc, char** argv) {
  using namespace avatar::deepfake;
  const auto flags = ParseFlags(argc, argv);
  const std::string mode = flags.count("mode") ? flags.at("mode") : "all";
  const int threads = Int(flags, "threads", 2);
  // The product's binaries install the caching allocator; --torch_cpu_cache=0 measures
  // libtorch's default (malloc per tensor).
  const bool cache = Int(flags, "torch_cpu_cache", 1) != 0;
  if (cache && !avatar::InstallTorchCpuCache().ok()) return 1;
  double peak = 0;
  if (mode == "peak" || mode == "all") peak = PeakMatmulGflops(threads, Int(flags, "repeats", 5));
  if (flags.count("peak_gflops")) peak = std::atof(flags.at("peak_gflops").c_str());
  if (mode == "train" || mode == "all") {
    if (Train(flags, peak) != 0) return 1;
  }
  if (mode == "infer" || mode == "all") {
    if (Infer(flags) != 0) return 1;
  }
  if (cache) {
    const avatar::TorchCpuCacheStats s = avatar::GetTorchCpuCacheStats();
    std::printf("torch_cpu_cache hits=%lld misses=%lld uncached=%lld peak_in_use_MiB=%.1f\n",
                static_cast<long long>(s.hits), static_cast<long long>(s.misses),
                static_cast<long long>(s.uncached), s.peak_in_use_bytes / 1048576.0);
  }
  return 0;
}

// The regressor solver's per-frame inference chain (issue #7 goal: >= 30 frames/s at 128² on
// 2 cores): e = E(D_S(E(crop))) with the deepfake (third argument 1: [E(D_S(E(crop))),
// E(crop)], the service's default since session 13), then the regressor's MLPs, on aligned
// crops, as the solve stage runs it (SegmentationEmbeddings + Regressor::Predict). Weights
// do not change the cost, so both models are freshly initialised / briefly trained.
//
//   regress_chain_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//                       [--torch_cpu_cache=0]   (libtorch's default allocator; the product's
//                                                binaries install the cache)
//                       [--benchmark_enable_random_interleaving=true]  (on a noisy VM)
//
// The fourth argument is the chain's precision: 0 float, 1 D_S in int8 (DeepfakeModel::Int8,
// the service default, MotionStageOptions::regressor_int8), 2 E and D_S in int8; the fifth
// the streams (MotionStageOptions::chain_streams: 2, one per core, is the default here); the
// sixth whether the regressor also reads its pseudo-label model's 52 weights
// (MotionStageOptions::regressor_reads_label_model, the default since session 24: the
// label model's LandmarkLabelModelOptions::ensemble MLPs run on each batch's landmarks
// first, as in the solve stage).
#include <benchmark/benchmark.h>

#include <cstring>
#include <map>
#include <memory>
#include <tuple>

#include "common/deepfake/model.h"
#include "common/deepfake/trainer.h"
#include "common/regress/regressor.h"
#include "common/util/torch_cpu_cache.h"
#include "services/motion/landmark_label_model.h"
#include "services/motion/motion_stages.h"
#include "services/motion/regress_data.h"

namespace avatar {
namespace {

std::vector<cv::Mat> RandomCrops(int n, int res) {
  cv::RNG rng(1);
  std::vector<cv::Mat> out;
  for (int i = 0; i < n; ++i) {
    cv::Mat m(res, res, CV_8UC3);
    rng.fill(m, cv::RNG::UNIFORM, 0, 256);
    out.push_back(m);
  }
  return out;
}

const deepfake::DeepfakeModel& Model(int res, int precision, int threads) {
  static auto* models =
      new std::map<std::tuple<int, int, int>, std::unique_ptr<deepfake::DeepfakeModel>>;
  auto& m = (*models)[{res, precision, threads}];
  if (m == nullptr) {
    deepfake::TrainOptions o;
    o.model.resolution = res;
    deepfake::TrainingData d;
    d.a = RandomCrops(4, res);
    d.b = RandomCrops(4, res);
    auto trainer = deepfake::Trainer::Create(o, d);
    if (!trainer.ok()) std::abort();
    auto bytes = (*trainer)->ExportModel();
    if (!bytes.ok()) std::abort();
    auto model = deepfake::DeepfakeModel::FromBytes(*bytes, threads);
    if (!model.ok()) std::abort();
    m = *std::move(model);
    if (precision > 0) {
      deepfake::Int8Options o;
      o.quantize_encoder = precision == 2;
      if (precision == 3) o.winograd_min_channels = 0;  // every convolution in int8
      auto q = m->Int8(RandomCrops(32, res), o);
      if (!q.ok()) std::abort();
      m = *std::move(q);
    }
  }
  return *m;
}

// A regressor of `dim` embedding columns (and the landmarks, as the solve stage's), briefly
// trained; dim 0 is a label model's member.
std::unique_ptr<regress::Regressor> BrieflyTrained(int dim, uint64_t seed) {
  regress::Embeddings e = regress::Embeddings::Random(64, dim);
  std::vector<regress::SyntheticExample> syn(64);
  for (auto& s : syn) {
    s.weights = Eigen::VectorXf::Constant(regress::kNumControls, 0.2f);
    s.landmarks.setConstant(0.5f);
  }
  regress::RegressorOptions o;
  o.landmark_inputs = dim == 0 || MotionStageOptions{}.regressor.landmark_inputs;
  o.stage1_steps = o.stage2_steps = 1;
  o.stage3_steps = 0;
  o.num_threads = 1;
  o.seed = seed;
  auto trained = regress::Regressor::Train(e, syn, regress::Embeddings(0, dim), {}, o);
  if (!trained.ok()) std::abort();
  return *std::move(trained);
}

const regress::Regressor& Regressor(int dim) {
  static auto* regressors = new std::map<int, std::unique_ptr<regress::Regressor>>;
  std::unique_ptr<regress::Regressor>& r = (*regressors)[dim];
  if (r == nullptr) r = BrieflyTrained(dim, 1);
  return *r;
}

// The pseudo-label model as the regress stage trains it: an ensemble of landmark-only
// regressors of the default widths.
const LandmarkLabelModel& LabelModel() {
  static const LandmarkLabelModel* model = [] {
    std::vector<std::unique_ptr<regress::Regressor>> members;
    const LandmarkLabelModelOptions o;
    for (int m = 0; m < o.ensemble; ++m) members.push_back(BrieflyTrained(0, o.seed + m));
    auto made = LandmarkLabelModel::FromMembers(std::move(members));
    if (!made.ok()) std::abort();
    return made->release();
  }();
  return *model;
}

// Args: resolution, batch, embedding (0: the swap's, 1: swap and input), precision (0 float,
// 1 int8 D_S (its 128-256-channel layers in float Winograd, the default), 2 int8 E and D_S,
// 3 int8 D_S with no Winograd layer, as before session 19), streams (1: one chain on all
// cores; 2: two batches at once, each on one torch thread, the solve stage's default on 2
// cores), label model (0: none; 1: its weights appended to the embedding, as by default).
// Frames/s = items_per_second.
void BM_Chain(benchmark::State& state) {
  const int res = static_cast<int>(state.range(0));
  const int batch = static_cast<int>(state.range(1));
  const EmbeddingKind kind =
      state.range(2) == 0 ? EmbeddingKind::kSwap : EmbeddingKind::kSwapAndInput;
  const int streams = static_cast<int>(state.range(4));
  const deepfake::DeepfakeModel& model =
      Model(res, static_cast<int>(state.range(3)), ChainModelThreads(streams));
  const bool reads_label_model = state.range(5) != 0;
  const int dim = model.options().latent_dim * (kind == EmbeddingKind::kSwap ? 1 : 2);
  const regress::Regressor& regressor =
      Regressor(dim + (reads_label_model ? regress::kNumControls : 0));
  const LandmarkLabelModel* label_model = reads_label_model ? &LabelModel() : nullptr;
  const std::vector<cv::Mat> crops = RandomCrops(batch * streams, res);
  regress::NormalizedLandmarks centre;
  centre.setConstant(0.5f);
  const std::vector<regress::NormalizedLandmarks> landmarks(
      regressor.reads_landmarks() || reads_label_model ? crops.size() : 0, centre);
  for (auto _ : state) {
    auto e = SegmentationEmbeddings(model, crops, batch, kind, streams);
    if (!e.ok()) state.SkipWithError("embedding failed");
    if (label_model != nullptr && e.ok()) {
      e = WithLabelModelWeights(*label_model, *e, landmarks);
      if (!e.ok()) state.SkipWithError("label model failed");
    }
    auto p = regressor.Predict(*e, landmarks);
    if (!p.ok()) state.SkipWithError("predict failed");
    benchmark::DoNotOptimize(p->data());
  }
  state.SetItemsProcessed(state.iterations() * batch * streams);
  // The analytic convolution and linear FLOPs of E, D_S and E per frame (the MLPs add
  // < 0.5 %), and the rate they ran at: against the machine's matmul peak
  // (deepfake_bench --mode=peak) this bounds the frames/s any schedule of these layers gets.
  const double flops = static_cast<double>(deepfake::EncodeDecodeFlops(model.options()) +
                                           deepfake::EncodeFlops(model.options()));
  state.counters["GFLOP_per_frame"] = flops / 1e9;
  state.counters["GFLOPs"] = benchmark::Counter(
      flops / 1e9 * state.iterations() * batch * streams, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Chain)
    ->ArgsProduct({{64}, {1, 8, 16, 32}, {0, 1}, {0, 1, 2, 3}, {1, 2}, {0, 1}})
    ->ArgsProduct({{128}, {1, 4, 8, 16, 32}, {0, 1}, {0, 1, 2, 3}, {1, 2}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace avatar

int main(int argc, char** argv) {
  bool cache = true;
  int kept = 1;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--torch_cpu_cache=0") == 0) {
      cache = false;

    } else {
      argv[kept++] = argv[i];
    }
  }
  argc = kept;
  if (cache && !avatar::InstallTorchCpuCache().ok()) return 1;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

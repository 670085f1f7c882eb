// Trainer and DeepfakeModel through the public (torch-free) API: resume equality,
// cancellation latency, checkpoints/previews in the object store, inference, bad input.
#include "common/deepfake/trainer.h"

#include <atomic>
#include <chrono>
#include <thread>

#include "common/deepfake/model.h"
#include "common/deepfake/test_store.h"
#include "common/deepfake/toy_domains.h"
#include "common/util/torch_cpu_cache.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"

namespace avatar::deepfake {
namespace {

using ::testing::HasSubstr;
using testing::DrawToyFace;
using testing::RandomToyPoses;
using testing::TestStore;
using testing::ToyStyle;

constexpr double kResumeLossTolerance = 1e-5;
constexpr double kMaxCancelLatencyS = 2.0;

TrainOptions SmallOptions() {
  TrainOptions o;
  o.model.resolution = 32;
  o.model.latent_dim = 32;
  o.model.encoder_width = 8;
  o.model.decoder_width = 8;
  o.model.max_channels = 64;
  o.model.image_disc_width = 8;
  o.model.latent_disc_hidden = 32;
  o.batch_size = 4;
  o.loss.gan_warmup_steps = 2;
  o.loss.recon_dssim_weight = 0.5;
  o.augment_a.allow_flip = true;
  o.augment_b.enabled = true;
  o.max_steps = 6;
  o.checkpoint_every = 0;
  o.preview_every = 0;
  o.num_threads = 1;
  o.learning_rate = 1e-3;
  return o;
}

TrainingData ToyData(int n, int res, bool masks) {
  TrainingData d;
  for (const auto& p : RandomToyPoses(n, 11)) {
    cv::Mat mask;
    d.a.push_back(DrawToyFace(p, res, ToyStyle::kA, &mask));
    if (masks) d.mask_a.push_back(mask);
  }
  for (const auto& p : RandomToyPoses(n, 12)) d.b.push_back(DrawToyFace(p, res, ToyStyle::kB));
  return d;
}

std::vector<TrainLosses> Steps(Trainer& t, int n) {
  std::vector<TrainLosses> out;
  for (int i = 0; i < n; ++i) {
    absl::StatusOr<TrainLosses> l = t.Step();
    EXPECT_TRUE(l.ok()) << l.status();
    if (l.ok()) out.push_back(*l);
  }
  return out;
}

void ExpectSameLosses(const TrainLosses& x, const TrainLosses& y) {
  EXPECT_NEAR(x.recon_a, y.recon_a, kResumeLossTolerance);
  EXPECT_NEAR(x.recon_b, y.recon_b, kResumeLossTolerance);
  EXPECT_NEAR(x.f_image, y.f_image, kResumeLossTolerance);
  EXPECT_NEAR(x.f_latent, y.f_latent, kResumeLossTolerance);
  EXPECT_NEAR(x.total, y.total, kResumeLossTolerance);
}

TEST(TrainerTest, ResumeContinuesTheSameRun) {
  const TrainOptions o = SmallOptions();
  const TrainingData data = ToyData(8, 32, /*masks=*/true);
  auto full = Trainer::Create(o, data);
  ASSERT_TRUE(full.ok()) << full.status();
  const std::vector<TrainLosses> reference = Steps(**full, 6);
  ASSERT_EQ(reference.size(), 6u);
  EXPECT_GT(reference[5].f_image, 0);  // GAN active after the 2-step warm-up
  EXPECT_NE(reference[3].recon_a, reference[4].recon_a);

  TestStore store;
  TrainerStorage storage{&store, "runs/r1/checkpoint.pt", ""};
  auto first = Trainer::Create(o, data, storage);
  ASSERT_TRUE(first.ok());
  Steps(**first, 3);
  ASSERT_TRUE((*first)->WriteCheckpoint().ok());
  first->reset();  // the process "dies"

  auto second = Trainer::Create(o, data, storage);
  ASSERT_TRUE(second.ok());
  absl::StatusOr<bool> resumed = (*second)->ResumeFromStore();
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_TRUE(*resumed);
  EXPECT_EQ((*second)->step(), 3);
  const std::vector<TrainLosses> rest = Steps(**second, 3);
  ASSERT_EQ(rest.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    SCOPED_TRACE(i + 4);
    ExpectSameLosses(rest[i], reference[3 + i]);
  }
}

TEST(TrainerTest, ResumeFromEmptyStoreStartsFresh) {
  TestStore store;
  auto t = Trainer::Create(SmallOptions(), ToyData(4, 32, false), {&store, "k/ckpt.pt", ""});
  ASSERT_TRUE(t.ok());
  absl::StatusOr<bool> resumed = (*t)->ResumeFromStore();
  ASSERT_TRUE(resumed.ok());
  EXPECT_FALSE(*resumed);
  EXPECT_EQ((*t)->step(), 0);
}

TEST(TrainerTest, CancelStopsWithinTwoSecondsAndCheckpoints) {
  TrainOptions o = SmallOptions();
  o.model.resolution = 64;
  o.model.latent_dim = 128;
  o.model.encoder_width = 8;
  o.model.decoder_width = 8;
  o.model.max_channels = 64;
  o.batch_size = 16;
  o.max_steps = 100000;
  TestStore store;
  auto t = Trainer::Create(o, ToyData(16, 64, false), {&store, "runs/c/checkpoint.pt", ""});
  ASSERT_TRUE(t.ok()) << t.status();
  CancelToken cancel;
  std::atomic<int> steps{0};
  RunCallbacks cb;
  cb.on_step = [&](const TrainProgress&) { ++steps; };
  absl::Status result;
  std::chrono::steady_clock::time_point returned;
  std::thread runner([&] {
    result = (*t)->Run(&cancel, cb).status();
    returned = std::chrono::steady_clock::now();
  });
  while (steps.load() < 2) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  // Land somewhere inside a step rather than on a boundary.
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  const auto cancelled_at = std::chrono::steady_clock::now();
  cancel.Cancel();
  runner.join();
  const double latency_s = std::chrono::duration<double>(returned - cancelled_at).count();
  EXPECT_LT(latency_s, kMaxCancelLatencyS);
  EXPECT_EQ(result.code(), absl::StatusCode::kCancelled);
  EXPECT_THAT(result.message(), HasSubstr("checkpoint written to runs/c/checkpoint.pt"));
  // The checkpoint holds exactly the completed steps.
  auto again = Trainer::Create(o, ToyData(16, 64, false), {&store, "runs/c/checkpoint.pt", ""});
  ASSERT_TRUE(again.ok());
  ASSERT_TRUE((*again)->ResumeFromStore().ok());
  EXPECT_EQ((*again)->step(), (*t)->step());
  EXPECT_GE((*t)->step(), 2);
  const auto save_start = std::chrono::steady_clock::now();
  ASSERT_TRUE((*t)->SaveCheckpoint().ok());
  std::cout << "cancel latency " << latency_s << " s after " << (*t)->step()
            << " steps; one checkpoint serialisation takes "
            << std::chrono::duration<double>(std::chrono::steady_clock::now() - save_start).count()
            << " s\n";
}

TEST(TrainerTest, RunWritesPreviewsCheckpointsAndProgress) {
  TrainOptions o = SmallOptions();
  o.max_steps = 4;
  o.checkpoint_every = 2;
  o.preview_every = 2;
  o.preview_count = 3;
  TestStore store;
  auto t = Trainer::Create(o, ToyData(5, 32, false), {&store, "run/ckpt.pt", "run/preview"});
  ASSERT_TRUE(t.ok());
  std::vector<double> fractions;
  std::vector<TrainProgress> progress;
  int previews = 0;
  RunCallbacks cb;
  cb.progress = [&](double f, const std::string& msg) {
    fractions.push_back(f);
    EXPECT_THAT(msg, HasSubstr("it/s"));
  };
  cb.on_step = [&](const TrainProgress& p) { progress.push_back(p); };
  cb.on_preview = [&](int64_t, const std::string&) { ++previews; };
  absl::StatusOr<TrainProgress> done = (*t)->Run(nullptr, cb);
  ASSERT_TRUE(done.ok()) << done.status();
  EXPECT_EQ(done->step, 4);
  ASSERT_EQ(progress.size(), 4u);
  EXPECT_GT(progress.back().it_per_s, 0);
  EXPECT_GE(progress[1].eta_s, 0);
  EXPECT_DOUBLE_EQ(fractions.back(), 1.0);
  EXPECT_EQ(previews, 2);
  absl::StatusOr<std::string> png = ReadObject(store, "run/preview/step_00000004.png");
  ASSERT_TRUE(png.ok()) << png.status();
  const cv::Mat grid =
      cv::imdecode(cv::Mat(1, png->size(), CV_8UC1, png->data()), cv::IMREAD_COLOR);
  EXPECT_EQ(grid.rows, 6 * 32);  // A, D_A(E(A)), B, D_B(E(B)), D_A(E(B)), D_B(E(A))
  EXPECT_EQ(grid.cols, 3 * 32);
  // Final checkpoint at the end: a model can be loaded straight from it.
  auto model = DeepfakeModel::Load(store, "run/ckpt.pt");
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_EQ((*model)->options().resolution, 32);
}

TEST(ModelTest, ExportedModelEncodesDecodesAndSwaps) {
  auto t = Trainer::Create(SmallOptions(), ToyData(4, 32, false));
  ASSERT_TRUE(t.ok());
  Steps(**t, 2);
  absl::StatusOr<std::string> bytes = (*t)->ExportModel();
  ASSERT_TRUE(bytes.ok());
  auto model = DeepfakeModel::FromBytes(*bytes, 1);
  ASSERT_TRUE(model.ok()) << model.status();
  const TrainingData d = ToyData(5, 48, false);  // other size: resized to 32
  absl::StatusOr<Latents> z = (*model)->Encode(d.b, /*batch_size=*/2);
  ASSERT_TRUE(z.ok()) << z.status();
  EXPECT_EQ(z->rows(), 5);
  EXPECT_EQ(z->cols(), 32);
  absl::StatusOr<std::vector<cv::Mat>> dec = (*model)->DecodeA(*z, 3);
  absl::StatusOr<std::vector<cv::Mat>> swap = (*model)->SwapToA(d.b, 4);
  ASSERT_TRUE(dec.ok() && swap.ok());
  ASSERT_EQ(dec->size(), 5u);
  ASSERT_EQ(swap->size(), 5u);
  EXPECT_EQ((*dec)[0].type(), CV_8UC3);
  EXPECT_EQ((*dec)[0].rows, 32);
  for (int i = 0; i < 5; ++i) EXPECT_LE(cv::norm((*dec)[i], (*swap)[i], cv::NORM_INF), 1);
  absl::StatusOr<std::vector<cv::Mat>> to_b = (*model)->SwapToB(d.a);
  ASSERT_TRUE(to_b.ok());
  EXPECT_EQ(to_b->size(), 5u);
  Latents wrong(2, 7);
  EXPECT_THAT((*model)->DecodeB(wrong).status().message(), HasSubstr("latent_dim is 32"));
}

TEST(TrainerTest, BadInputIsRejectedWithReasons) {
  TrainingData empty_a = ToyData(3, 32, false);
  empty_a.a.clear();
  auto t = Trainer::Create(SmallOptions(), empty_a);
  EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(t.status().message(), HasSubstr("images on both sides"));

  TrainingData masks = ToyData(3, 32, true);
  masks.mask_a.pop_back();
  t = Trainer::Create(SmallOptions(), masks);
  EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(t.status().message(), HasSubstr("one per image"));

  absl::StatusOr<TrainingData> decoded = DecodeTrainingData({"not a png"}, {});
  EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(decoded.status().message(), HasSubstr("a[0] (9 bytes) does not decode"));

  auto junk = DeepfakeModel::FromBytes("junk");
  EXPECT_EQ(junk.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(junk.status().message(), HasSubstr("not a torch archive"));

  auto small = Trainer::Create(SmallOptions(), ToyData(3, 32, false));
  ASSERT_TRUE(small.ok());
  absl::StatusOr<std::string> model = (*small)->ExportModel();
  ASSERT_TRUE(model.ok());
  absl::Status s = (*small)->RestoreCheckpoint(*model);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("a model export cannot resume"));

  TrainOptions other = SmallOptions();
  other.model.resolution = 48;
  auto wider = Trainer::Create(other, ToyData(3, 32, false));
  ASSERT_TRUE(wider.ok());
  absl::StatusOr<std::string> ckpt = (*wider)->SaveCheckpoint();
  ASSERT_TRUE(ckpt.ok());
  s = (*small)->RestoreCheckpoint(*ckpt);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("checkpoint resolution 48"));
}

// A priority map per image: a box in the lower middle of the crop (where a toy mouth is).
std::vector<cv::Mat> BoxPriority(size_t n, int res) {
  std::vector<cv::Mat> out;
  for (size_t i = 0; i < n; ++i) {
    cv::Mat m = cv::Mat::zeros(res, res, CV_8UC1);
    m(cv::Rect(res / 4, res / 2, res / 2, res / 4)).setTo(255);
    out.push_back(m);
  }
  return out;
}

TEST(TrainerTest, PriorityTermIsAddedWithItsWeight) {
  // Same seed, data and draws: the first step's reconstruction differs only by the priority
  // term, which is linear in its weight (0, 1, 2).
  TrainingData d = ToyData(6, 32, true);
  d.priority_a = BoxPriority(d.a.size(), 32);
  d.priority_b = BoxPriority(d.b.size(), 32);
  std::vector<TrainLosses> first;
  for (double w : {0.0, 1.0, 2.0}) {
    TrainOptions o = SmallOptions();
    o.loss.priority_weight = w;
    auto t = Trainer::Create(o, d);
    ASSERT_TRUE(t.ok()) << t.status();
    const std::vector<TrainLosses> l = Steps(**t, 1);
    ASSERT_EQ(l.size(), 1u);
    first.push_back(l[0]);
  }
  for (auto side : {&TrainLosses::recon_a, &TrainLosses::recon_b}) {
    const double d1 = first[1].*side - first[0].*side;
    const double d2 = first[2].*side - first[0].*side;
    EXPECT_GT(d1, 1e-4);
    EXPECT_NEAR(d2, 2 * d1, 1e-4 + 1e-3 * d1);
  }
  // Without maps the weight changes nothing.
  TrainingData plain = ToyData(6, 32, true);
  TrainOptions o = SmallOptions();
  o.loss.priority_weight = 2.0;
  auto t = Trainer::Create(o, plain);
  ASSERT_TRUE(t.ok());
  const std::vector<TrainLosses> l = Steps(**t, 1);
  ASSERT_EQ(l.size(), 1u);
  EXPECT_NEAR(l[0].recon_a, first[0].recon_a, 1e-6);

  TrainingData short_maps = d;
  short_maps.priority_b.pop_back();
  auto bad = Trainer::Create(o, short_maps);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("priority maps must be absent or one per image"));
  o.loss.priority_weight = -1;
  EXPECT_EQ(Trainer::Create(o, d).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(TrainerTest, DecodesImageBlobs) {
  std::vector<uchar> png;
  cv::imencode(".png", DrawToyFace({}, 40, ToyStyle::kA), png);
  const std::string blob(png.begin(), png.end());
  absl::StatusOr<TrainingData> d = DecodeTrainingData({blob, blob}, {blob}, {blob, blob});
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->a.size(), 2u);
  EXPECT_EQ(d->mask_a[0].channels(), 1);
  EXPECT_EQ(d->b[0].cols, 40);
}

// The caching tensor allocator the binaries install changes where tensors live, never what
// a step computes: the same run gives bit-identical losses with and without it. (Installs
// the cache for the rest of this binary, hence last.)
TEST(TrainerTest, CachingAllocatorTrainsTheSameRun) {
  ASSERT_FALSE(TorchCpuCacheInstalled());
  const TrainOptions o = SmallOptions();
  const TrainingData data = ToyData(8, 32, /*masks=*/true);
  auto plain = Trainer::Create(o, data);
  ASSERT_TRUE(plain.ok());
  const std::vector<TrainLosses> reference = Steps(**plain, 6);
  plain->reset();

  ASSERT_TRUE(InstallTorchCpuCache().ok());
  auto cached = Trainer::Create(o, data);
  ASSERT_TRUE(cached.ok());
  const std::vector<TrainLosses> again = Steps(**cached, 6);
  ASSERT_EQ(again.size(), reference.size());
  for (size_t i = 0; i < again.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(again[i].total, reference[i].total);
    EXPECT_EQ(again[i].recon_a, reference[i].recon_a);
    EXPECT_EQ(again[i].f_image, reference[i].f_image);
  }
  EXPECT_GT(GetTorchCpuCacheStats().hits, 0);
}

}  // namespace
}  // namespace avatar::deepfake

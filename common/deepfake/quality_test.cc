// End-to-end quality check on two synthetic domains (toy_domains.h): unpaired training
// with a fixed step budget must (1) reconstruct both sides and (2) translate: the swap
// D_A(E(I_B)) of an unseen pose must be nearer to the A image of the same pose than to the
// A images of other poses.
#include <cstdio>
#include <cstdlib>

#include "common/deepfake/model.h"
#include "common/deepfake/toy_domains.h"
#include "common/deepfake/trainer.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace avatar::deepfake {
namespace {

using testing::DrawToyFaces;
using testing::RandomToyPoses;
using testing::ToyStyle;

constexpr int kRes = 32;
constexpr int kTrainPerSide = 64;
constexpr int kTestPoses = 24;
constexpr int kSteps = 1500;  // ~50 s on one thread of the 2-core dev VM
// Mean absolute reconstruction error in [0, 1] units on the training images.
constexpr double kMaxReconL1 = 0.065;  // predicting the mean image scores ~0.10
// Fraction of unseen poses whose swap's nearest A image (of kTestPoses) is its own pose
// (seeds 1-4 gave 0.71-0.92), and of (own, other) pose pairs where the own pose is nearer
// (0.98-1.00; a swap that ignored the pose would score about 0.5).
constexpr double kMinSwapTop1Rate = 0.6;
constexpr double kMinSwapPairwiseRate = 0.9;

double MeanAbs(const cv::Mat& x, const cv::Mat& y) {
  return cv::norm(x, y, cv::NORM_L1) / (255.0 * x.total() * x.channels());
}

// Pose comparison at 8x8: after a short CPU budget the swap is a blurry head at the
// right place, so compare coarse layouts, not texture detail the budget cannot learn.
double CoarseDistance(const cv::Mat& x, const cv::Mat& y) {
  cv::Mat sx, sy;
  cv::resize(x, sx, cv::Size(8, 8), 0, 0, cv::INTER_AREA);
  cv::resize(y, sy, cv::Size(8, 8), 0, 0, cv::INTER_AREA);
  return MeanAbs(sx, sy);
}

// Trains once for the suite (the expensive part); each test checks one property.
class QualityTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    TrainOptions o;
    o.model.resolution = kRes;
    o.model.latent_dim = 64;
    o.model.encoder_width = 8;
    o.model.decoder_width = 8;
    o.model.max_channels = 64;
    o.model.image_disc_width = 8;
    o.model.latent_disc_hidden = 64;
    o.batch_size = 8;
    o.learning_rate = 1e-3;
    o.loss.gan_warmup_steps = 100;
    o.loss.latent_gan_weight = 0.1;
    o.loss.image_gan_weight = 0.02;
    o.augment_a.rotation_deg = 3;
    o.augment_a.warp = 0.02;
    o.max_steps = kSteps;
    o.checkpoint_every = 0;
    o.preview_every = 0;
    o.seed = 3;
    // One intra-op thread: on a shared CI box, OpenMP threads spin-waiting on busy cores
    // make small models several times slower than one thread; this checks quality only.
    o.num_threads = 1;
    // Overrides for tuning runs only; CI uses the constants above.
    if (const char* steps = std::getenv("DEEPFAKE_QUALITY_STEPS")) o.max_steps = std::atoi(steps);
    if (const char* seed = std::getenv("DEEPFAKE_QUALITY_SEED")) o.seed = std::atoi(seed);
    data_ = new TrainingData;
    data_->a = DrawToyFaces(RandomToyPoses(kTrainPerSide, 101), kRes, ToyStyle::kA);
    data_->b = DrawToyFaces(RandomToyPoses(kTrainPerSide, 202), kRes, ToyStyle::kB);  // unpaired
    auto trainer = Trainer::Create(o, *data_);
    ASSERT_TRUE(trainer.ok()) << trainer.status();
    RunCallbacks cb;
    cb.on_step = [](const TrainProgress& p) {
      if (p.step % 100 == 0) {
        std::printf("step %lld recon A %.4f B %.4f f_image %.3f f_latent %.3f\n",
                    static_cast<long long>(p.step), p.losses.recon_a, p.losses.recon_b,
                    p.losses.f_image, p.losses.f_latent);
      }
    };
    absl::StatusOr<TrainProgress> done = (*trainer)->Run(nullptr, cb);
    ASSERT_TRUE(done.ok()) << done.status();
    std::printf("trained %lld steps at %.2f it/s\n", static_cast<long long>(done->step),
                done->it_per_s);
    if (const char* dir = std::getenv("DEEPFAKE_QUALITY_PREVIEW")) {  // for eyeballing
      absl::StatusOr<std::string> png = (*trainer)->RenderPreviewPng();
      FILE* f = std::fopen((std::string(dir) + "/quality_preview.png").c_str(), "wb");
      if (png.ok() && f != nullptr) std::fwrite(png->data(), 1, png->size(), f);
      if (f != nullptr) std::fclose(f);
    }
    absl::StatusOr<std::string> bytes = (*trainer)->ExportModel();
    ASSERT_TRUE(bytes.ok());
    auto model = DeepfakeModel::FromBytes(*bytes);
    ASSERT_TRUE(model.ok()) << model.status();
    model_ = model->release();
  }
  static void TearDownTestSuite() {
    delete model_;
    delete data_;
  }
  static TrainingData* data_;
  static DeepfakeModel* model_;
};
TrainingData* QualityTest::data_ = nullptr;
DeepfakeModel* QualityTest::model_ = nullptr;

TEST_F(QualityTest, ReconstructsBothDomains) {
  ASSERT_NE(model_, nullptr);
  auto za = model_->Encode(data_->a);
  auto zb = model_->Encode(data_->b);
  ASSERT_TRUE(za.ok() && zb.ok());
  auto ra = model_->DecodeA(*za);
  auto rb = model_->DecodeB(*zb);
  ASSERT_TRUE(ra.ok() && rb.ok());
  double l1a = 0, l1b = 0;
  for (int i = 0; i < kTrainPerSide; ++i) {
    l1a += MeanAbs((*ra)[i], data_->a[i]) / kTrainPerSide;
    l1b += MeanAbs((*rb)[i], data_->b[i]) / kTrainPerSide;
  }
  std::printf("reconstruction L1: A %.4f B %.4f (max %.3f)\n", l1a, l1b, kMaxReconL1);
  EXPECT_LT(l1a, kMaxReconL1);
  EXPECT_LT(l1b, kMaxReconL1);
}

// The swap D_A(E(I_B)) of an unseen pose lands on that pose (see toy_domains.h for why
// domain B is drawn on black).
TEST_F(QualityTest, SwapLandsOnTheSamePose) {
  ASSERT_NE(model_, nullptr);
  const auto poses = RandomToyPoses(kTestPoses, 303);  // unseen by training
  const std::vector<cv::Mat> test_a = DrawToyFaces(poses, kRes, ToyStyle::kA);
  const std::vector<cv::Mat> test_b = DrawToyFaces(poses, kRes, ToyStyle::kB);
  auto swapped = model_->SwapToA(test_b);
  ASSERT_TRUE(swapped.ok());
  int top1 = 0, pairs_won = 0;
  for (int i = 0; i < kTestPoses; ++i) {
    const double own = CoarseDistance((*swapped)[i], test_a[i]);
    bool nearest = true;
    for (int j = 0; j < kTestPoses; ++j) {
      if (j == i) continue;
      const double other = CoarseDistance((*swapped)[i], test_a[j]);
      pairs_won += own < other;
      nearest = nearest && own < other;
    }
    top1 += nearest;
  }
  const double top1_rate = static_cast<double>(top1) / kTestPoses;
  std::printf("swap D_A(E(B)) nearest to own pose: %d / %d (%.2f, min %.2f); pairwise %.3f\n",
              top1, kTestPoses, top1_rate, kMinSwapTop1Rate,
              static_cast<double>(pairs_won) / (kTestPoses * (kTestPoses - 1)));
  EXPECT_GE(top1_rate, kMinSwapTop1Rate);
  EXPECT_GE(static_cast<double>(pairs_won) / (kTestPoses * (kTestPoses - 1)),
            kMinSwapPairwiseRate);
}

}  // namespace
}  // namespace avatar::deepfake

// Unit tests of the torch-level pieces: network shapes, loss values and signs,
// augmentation, image <-> tensor conversion, the analytic FLOP count, option validation.
#include "common/deepfake/ops.h"

#include <torch/torch.h>

#include "common/deepfake/networks.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgproc.hpp"

namespace avatar::deepfake {
namespace {

using ::testing::HasSubstr;

constexpr double kExact = 1e-6;

ModelOptions Tiny(int res) {
  ModelOptions m;
  m.resolution = res;
  m.latent_dim = 16;
  m.encoder_width = 4;
  m.decoder_width = 4;
  m.max_channels = 32;
  m.image_disc_width = 4;
  m.latent_disc_hidden = 8;
  return m;
}

TEST(NetworksTest, ShapesAtEveryResolution) {
  torch::NoGradGuard no_grad;
  for (int res : {32, 64, 128, 256, 384}) {
    SCOPED_TRACE(res);
    const ModelOptions m = Tiny(res);
    ASSERT_TRUE(m.Validate().ok());
    Networks nets(m);
    const torch::Tensor x = torch::rand({2, 3, res, res});
    const torch::Tensor z = nets.encoder->forward(x);
    EXPECT_EQ(z.sizes(), (std::vector<int64_t>{2, 16}));
    for (Decoder* d : {&nets.decoder_a, &nets.decoder_b}) {
      const torch::Tensor y = (*d)->forward(z);
      EXPECT_EQ(y.sizes(), (std::vector<int64_t>{2, 3, res, res}));
      EXPECT_TRUE(torch::isfinite(y).all().item<bool>());
    }
    EXPECT_EQ(nets.image_disc->forward(x).sizes(),
              (std::vector<int64_t>{2, 1, res / 8, res / 8}));
    EXPECT_EQ(nets.latent_disc->forward(z).sizes(), (std::vector<int64_t>{2, 1}));
  }
  EXPECT_EQ(Tiny(384).BottleneckSide(), 3);
  EXPECT_EQ(Tiny(128).BottleneckSide(), 4);
  EXPECT_EQ(Tiny(64).Stages(), 4);
}

TEST(NetworksTest, DecodersAreSeparate) {
  Networks nets(Tiny(32));
  const auto pa = nets.decoder_a->parameters(), pb = nets.decoder_b->parameters();
  ASSERT_EQ(pa.size(), pb.size());
  for (size_t i = 0; i < pa.size(); ++i) EXPECT_NE(pa[i].data_ptr(), pb[i].data_ptr());
}

TEST(LossTest, PerfectDiscriminatorGivesZeroAndWorstGivesTwo) {
  const torch::Tensor zeros = torch::zeros({4, 1, 2, 2}), ones = torch::ones({4, 1, 2, 2});
  for (GanNorm norm : {GanNorm::kL1, GanNorm::kL2}) {
    // f = ||G(fake)|| + ||1 - G(real)||: a perfect discriminator (fake -> 0, real -> 1)
    // scores 0, the minimum; a fully fooled one scores 2.
    EXPECT_NEAR(DiscriminatorObjective(zeros, ones, norm).item<double>(), 0.0, kExact);
    EXPECT_NEAR(DiscriminatorObjective(ones, zeros, norm).item<double>(), 2.0, kExact);
    // The generator's term ||1 - G(fake)|| is 1 (worst) against a perfect discriminator.
    EXPECT_NEAR(GanDistance(zeros, 1, norm).item<double>(), 1.0, kExact);
    EXPECT_NEAR(GanDistance(ones, 1, norm).item<double>(), 0.0, kExact);
  }
  const torch::Tensor half = torch::full({4, 1}, 0.5);
  EXPECT_NEAR(DiscriminatorObjective(half, half, GanNorm::kL1).item<double>(), 1.0, kExact);
  EXPECT_NEAR(DiscriminatorObjective(half, half, GanNorm::kL2).item<double>(), 0.5, kExact);
}

TEST(LossTest, GradientSignsMatchMinimiserAndMaximiser) {
  // Discriminator descent on f lowers G(fake) and raises G(real); the generator's
  // (D_A / E) descent on ||1 - G(fake)|| raises G(fake), i.e. it ascends f.
  torch::Tensor fake = torch::full({3, 1}, 0.4, torch::requires_grad());
  torch::Tensor real = torch::full({3, 1}, 0.6, torch::requires_grad());
  DiscriminatorObjective(fake, real, GanNorm::kL1).backward();
  EXPECT_GT(fake.grad().min().item<double>(), 0);
  EXPECT_LT(real.grad().max().item<double>(), 0);
  torch::Tensor fake2 = torch::full({3, 1}, 0.4, torch::requires_grad());
  GanDistance(fake2, 1, GanNorm::kL1).backward();
  EXPECT_LT(fake2.grad().max().item<double>(), 0);
}

TEST(LossTest, MaskRestrictsReconstructionToTheFace) {
  const torch::Tensor target = torch::zeros({1, 3, 4, 4});
  torch::Tensor pred = torch::zeros({1, 3, 4, 4});
  pred.narrow(3, 0, 2).fill_(0.5);  // error only in the left half
  torch::Tensor mask = torch::zeros({1, 1, 4, 4});
  mask.narrow(3, 2, 2).fill_(1);    // face only in the right half
  EXPECT_NEAR(MaskedL1(pred, target, mask, 0.0).item<double>(), 0.0, kExact);
  EXPECT_NEAR(MaskedL1(pred, target, torch::Tensor(), 0.0).item<double>(), 0.25, kExact);
  EXPECT_NEAR(MaskedL1(pred, target, 1 - mask, 0.0).item<double>(), 0.5, kExact);
  // outside weight 1 = unmasked mean.
  EXPECT_NEAR(MaskedL1(pred, target, mask, 1.0).item<double>(), 0.25, 1e-5);
}

TEST(LossTest, DssimIsZeroForIdenticalImagesOnly) {
  torch::manual_seed(3);
  const torch::Tensor x = torch::rand({2, 3, 16, 16});
  EXPECT_NEAR(MaskedDssim(x, x, torch::Tensor(), 0, 7).item<double>(), 0.0, 1e-5);
  EXPECT_GT(MaskedDssim(x, torch::rand({2, 3, 16, 16}), torch::Tensor(), 0, 7).item<double>(),
            0.2);
}

TEST(AugmentTest, ZeroRangesAreIdentityAndWarpOnlyTouchesTheInput) {
  at::Generator gen = at::detail::createCPUGenerator(5);
  torch::manual_seed(4);
  const torch::Tensor x = torch::rand({3, 3, 16, 16});
  AugmentOptions off;
  off.enabled = false;
  EXPECT_TRUE(Augment(x, torch::Tensor(), off, gen).input.equal(x));
  AugmentOptions a;
  a.rotation_deg = a.scale = a.shift = a.brightness = a.contrast = a.channel_gain = 0;
  a.warp = 0.05;
  const Augmented out = Augment(x, torch::ones({3, 1, 16, 16}), a, gen);
  EXPECT_LT((out.target - x).abs().max().item<double>(), 1e-5);
  EXPECT_GT((out.input - x).abs().max().item<double>(), 0.01);
  EXPECT_LT((out.mask - 1).abs().max().item<double>(), 1e-5);
}

TEST(AugmentTest, FlipsOnlyWhenAllowed) {
  at::Generator gen = at::detail::createCPUGenerator(6);
  const torch::Tensor x = torch::rand({16, 3, 8, 8});
  AugmentOptions a;
  a.rotation_deg = a.scale = a.shift = a.warp = a.brightness = a.contrast = a.channel_gain = 0;
  EXPECT_LT((Augment(x, torch::Tensor(), a, gen).target - x).abs().max().item<double>(), 1e-5);
  a.allow_flip = true;
  const torch::Tensor t = Augment(x, torch::Tensor(), a, gen).target;
  int flipped = 0;
  for (int i = 0; i < 16; ++i) {
    const bool same = (t[i] - x[i]).abs().max().item<double>() < 1e-5;
    const bool mirrored = (t[i] - x[i].flip({2})).abs().max().item<double>() < 1e-5;
    EXPECT_TRUE(same || mirrored) << i;
    flipped += mirrored;
  }
  EXPECT_GT(flipped, 0);
  EXPECT_LT(flipped, 16);
}

TEST(ConversionTest, BgrMatsBecomeRgbTensorsAndBack) {
  cv::Mat bgr(8, 8, CV_8UC3, cv::Scalar(10, 20, 30));
  absl::StatusOr<torch::Tensor> t = ImagesToTensor({bgr, bgr}, 8, "a");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->sizes(), (std::vector<int64_t>{2, 3, 8, 8}));
  EXPECT_EQ(t->index({0, 0, 0, 0}).item<int>(), 30);  // R
  EXPECT_EQ(t->index({1, 2, 7, 7}).item<int>(), 10);  // B
  const std::vector<cv::Mat> back = TensorToImages(t->to(torch::kFloat) / 255);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(cv::norm(back[1], bgr, cv::NORM_INF), 0);
  absl::StatusOr<torch::Tensor> bad = ImagesToTensor({bgr, cv::Mat()}, 8, "b");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("b[1] is empty"));
}

TEST(FlopsTest, HandCountedTinyModel) {
  ModelOptions m = Tiny(32);
  m.latent_dim = 8;
  m.decoder_res_blocks = false;
  // Encoder: 3 stride-2 convs 5x5 (3->4 @16^2, 4->8 @8^2, 8->16 @4^2) + fc 256->8.
  const int64_t enc = 2 * (3 * 4 * 25 * 256 + 4 * 8 * 25 * 64 + 8 * 16 * 25 * 16 + 256 * 8);
  // Decoder: fc 8->32x4x4, convs 32->64 @4^2, 16->32 @8^2, 8->16 @16^2 (3x3), out 4->3 @32^2.
  const int64_t dec =
      2 * (8 * 512 + 32 * 64 * 9 * 16 + 16 * 32 * 9 * 64 + 8 * 16 * 9 * 256 + 4 * 3 * 1024);
  EXPECT_EQ(EncodeFlops(m), enc);
  EXPECT_EQ(EncodeDecodeFlops(m), enc + dec);
  TrainOptions t;
  t.model = m;
  EXPECT_GT(TrainingStepFlops(t, true), TrainingStepFlops(t, false));
  EXPECT_GT(TrainingStepFlops(t, false), 3 * t.batch_size * 2 * (enc + dec) / 2);
}

TEST(OptionsTest, ValidateNamesTheProblem) {
  ModelOptions m;
  m.resolution = 100;
  EXPECT_EQ(m.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.Validate().message(), HasSubstr("multiple of 16"));
  TrainOptions t;
  t.max_steps = 0;
  EXPECT_THAT(t.Validate().message(), HasSubstr("needs a budget"));
  t = TrainOptions();
  t.augment_a.warp = 0.9;
  EXPECT_THAT(t.Validate().message(), HasSubstr("warp in [0,0.2]"));
  EXPECT_TRUE(TrainOptions().Validate().ok());
}

}  // namespace
}  // namespace avatar::deepfake

// WinogradConv3x3 against libtorch's own convolution of the same layer.
#include "common/deepfake/winograd.h"

#include <gtest/gtest.h>

namespace avatar::deepfake {
namespace {

torch::nn::Conv2d Layer(int c_in, int c_out, int k, int stride, int pad, bool bias = true) {
  return torch::nn::Conv2d(
      torch::nn::Conv2dOptions(c_in, c_out, k).stride(stride).padding(pad).bias(bias));
}

// Max |winograd - direct| over max |direct|.
double RelativeError(torch::nn::Conv2d conv, const torch::Tensor& x) {
  torch::NoGradGuard no_grad;
  const WinogradConv3x3 w(*conv);
  const torch::Tensor got = w.Forward(x);
  const torch::Tensor want = conv->forward(x);
  EXPECT_EQ(got.sizes(), want.sizes());
  EXPECT_TRUE(got.is_contiguous(torch::MemoryFormat::ChannelsLast));
  return (got - want).abs().max().item<double>() / want.abs().max().item<double>();
}

TEST(WinogradConv3x3Test, MatchesTheDirectConvolution) {
  torch::manual_seed(1);
  // Sides that are and are not multiples of the 4x4 output tile, 1x1 images, channel
  // counts on and off the 64-channel transform chunk, batches across tile blocks.
  const struct {
    int n, c_in, c_out, h, w;
  } cases[] = {{2, 3, 5, 7, 9},    {1, 64, 32, 8, 8},  {3, 130, 17, 5, 13},
               {1, 16, 16, 1, 1},  {40, 8, 24, 4, 4},  {2, 256, 64, 16, 16}};
  for (const auto& c : cases) {
    SCOPED_TRACE(testing::Message() << c.n << "x" << c.c_in << "x" << c.h << "x" << c.w
                                    << " -> " << c.c_out);
    const torch::nn::Conv2d conv = Layer(c.c_in, c.c_out, 3, 1, 1);
    const torch::Tensor x = torch::randn({c.n, c.c_in, c.h, c.w});
    EXPECT_LT(RelativeError(conv, x), 1e-5);
    EXPECT_LT(RelativeError(conv, x.contiguous(torch::MemoryFormat::ChannelsLast)), 1e-5);
  }
}

TEST(WinogradConv3x3Test, LayerWithoutBias) {
  torch::manual_seed(2);
  const torch::nn::Conv2d conv = Layer(12, 10, 3, 1, 1, /*bias=*/false);
  EXPECT_LT(RelativeError(conv, torch::randn({2, 12, 10, 6})), 1e-5);
}

TEST(WinogradConv3x3Test, FusesTheLeakyRelu) {
  torch::manual_seed(4);
  torch::NoGradGuard no_grad;
  torch::nn::Conv2d conv = Layer(24, 40, 3, 1, 1);
  const WinogradConv3x3 w(*conv);
  const torch::Tensor x = torch::randn({3, 24, 9, 11});
  for (const double slope : {0.0, 0.1, 0.2}) {
    SCOPED_TRACE(slope);
    const torch::Tensor want = torch::leaky_relu(conv->forward(x), slope);
    const torch::Tensor got = w.Forward(x, slope);
    EXPECT_LT((got - want).abs().max().item<double>() / want.abs().max().item<double>(), 1e-5);
  }
  EXPECT_THROW(w.Forward(x, 1.5), c10::Error);
  EXPECT_THROW(w.Forward(x, -0.1), c10::Error);
}

TEST(WinogradConv3x3Test, SameResultOnOneThreadAndTwo) {
  torch::manual_seed(3);
  torch::NoGradGuard no_grad;
  const torch::nn::Conv2d conv = Layer(32, 48, 3, 1, 1);
  const WinogradConv3x3 w(*conv);
  const torch::Tensor x = torch::randn({8, 32, 20, 20});  // 200 tiles: 4 blocks
  const int threads = at::get_num_threads();
  at::set_num_threads(1);
  const torch::Tensor one = w.Forward(x);
  at::set_num_threads(2);
  const torch::Tensor two = w.Forward(x);
  at::set_num_threads(threads);
  EXPECT_TRUE(torch::equal(one, two));
}

TEST(WinogradConv3x3Test, AppliesOnlyToStrideOnePaddingOne3x3) {
  EXPECT_TRUE(WinogradConv3x3::Applies(*Layer(4, 4, 3, 1, 1)));
  EXPECT_FALSE(WinogradConv3x3::Applies(*Layer(4, 4, 3, 2, 1)));
  EXPECT_FALSE(WinogradConv3x3::Applies(*Layer(4, 4, 3, 1, 0)));
  EXPECT_FALSE(WinogradConv3x3::Applies(*Layer(4, 4, 5, 2, 2)));
  EXPECT_FALSE(WinogradConv3x3::Applies(*Layer(4, 4, 1, 1, 0)));
  EXPECT_FALSE(WinogradConv3x3::Applies(*torch::nn::Conv2d(
      torch::nn::Conv2dOptions(4, 4, 3).padding(1).groups(2))));
}

TEST(WinogradConv3x3Test, RejectsTheWrongChannelCount) {
  torch::NoGradGuard no_grad;
  const WinogradConv3x3 w(*Layer(4, 4, 3, 1, 1));
  EXPECT_THROW(w.Forward(torch::randn({1, 5, 8, 8})), c10::Error);
}

TEST(WinogradConv3x3Test, EmptyBatch) {
  torch::NoGradGuard no_grad;
  const WinogradConv3x3 w(*Layer(4, 6, 3, 1, 1));
  EXPECT_EQ(w.Forward(torch::randn({0, 4, 8, 8})).sizes(), torch::IntArrayRef({0, 6, 8, 8}));
}

}  // namespace
}  // namespace avatar::deepfake

// Winograd F(4x4, 3x3) convolution (Lavin & Gray, "Fast Algorithms for Convolutional Neural
// Networks", 2016) for float inference of the decoders' 3x3, stride-1, padding-1
// convolutions. Each 6x6 input tile is transformed (B^T d B), multiplied per transform point
// by the pre-transformed weights (G g G^T) as one batched GEMM through libtorch's BLAS, and
// transformed back (A^T m A) into a 4x4 output tile: 36 multiplies per output tile and
// channel pair instead of 144, at float precision (relative error ~1e-5 against the direct
// convolution here). On this project's AVX2 VM it ran the 128² decoder's 256-channel layers
// at up to 2.1x the speed of oneDNN's int8 kernels and the 32-64-channel ones at 0.2-0.8x,
// where the transforms' memory traffic is not paid back (docs/PERFORMANCE.md, session 19),
// hence Int8Options::winograd_min_channels.
//
// Internal to avatar_deepfake (includes <torch/torch.h>).
#ifndef AVATAR_COMMON_DEEPFAKE_WINOGRAD_H_
#define AVATAR_COMMON_DEEPFAKE_WINOGRAD_H_

#include <torch/torch.h>

namespace avatar::deepfake {

class WinogradConv3x3 {
 public:
  // True for a 3x3 convolution with stride 1, padding 1, dilation 1 and one group.
  static bool Applies(const torch::nn::Conv2dImpl& conv);
  // Transforms conv's weights (Applies(conv) must hold); the layer itself is not kept.
  explicit WinogradConv3x3(const torch::nn::Conv2dImpl& conv);

  int64_t in_channels() const { return u_.size(1); }
  int64_t out_channels() const { return u_.size(2); }

  // x: float [N, C, H, W], any memory format -> float [N, OC, H, W] in channels-last
  // memory, the same values as the layer's forward to float rounding, then through
  // LeakyReLU(leaky_slope) (in [0, 1]; 1, the default, is none). Parallel over tile blocks
  // on libtorch's intra-op threads. The caller holds a NoGradGuard.
  torch::Tensor Forward(const torch::Tensor& x, double leaky_slope = 1.0) const;

 private:
  torch::Tensor u_;     // [36, C, OC]: G g G^T per transform point, input-major
  torch::Tensor bias_;  // [OC] (zeros when the layer has none)
};

}  // namespace avatar::deepfake

#endif  // AVATAR_COMMON_DEEPFAKE_WINOGRAD_H_

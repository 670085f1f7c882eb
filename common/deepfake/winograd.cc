#include "common/deepfake/winograd.h"

#include <algorithm>
#include <cstring>
#include <vector>

namespace avatar::deepfake {
namespace {

constexpr int kTile = 4;                  // output tile side
constexpr int kIn = kTile + 2;            // input tile side
constexpr int kPoints = kIn * kIn;        // transform points
constexpr int64_t kMaxTileBlock = 64;     // tiles per GEMM (128-1024 ran slower)
constexpr int kChannelChunk = 64;         // channels per transform pass (L1-sized scratch)

// The transforms run on kChannelChunk channels at a time, vectorised over channels (NHWC
// keeps a pixel's channels contiguous). Built for AVX2 and for the baseline, picked at load.
#define AVATAR_WINOGRAD_CLONES __attribute__((target_clones("avx2", "default")))

// V[p] for one tile: src holds the 36 input pixels' channel rows (row-major over the 6x6
// tile; a shared zero row outside the image), dst the 36 transform points' rows.
// B^T = [4 0 -5 0 1 0; 0 -4 -4 1 1 0; 0 4 -4 -1 1 0; 0 -2 -1 2 1 0; 0 2 -1 -2 1 0;
//        0 4 0 -5 0 1], applied down the columns, then along the rows.
AVATAR_WINOGRAD_CLONES void InputTile(const float* const* src, int64_t channels,
                                      float* const* dst) {
  alignas(32) float s[kPoints][kChannelChunk];
  for (int64_t c0 = 0; c0 < channels; c0 += kChannelChunk) {
    const int n = static_cast<int>(std::min<int64_t>(kChannelChunk, channels - c0));
    for (int j = 0; j < kIn; ++j) {
      const float *d0 = src[j] + c0, *d1 = src[6 + j] + c0, *d2 = src[12 + j] + c0,
                  *d3 = src[18 + j] + c0, *d4 = src[24 + j] + c0, *d5 = src[30 + j] + c0;
      for (int c = 0; c < n; ++c) {
        const float a0 = d0[c], a1 = d1[c], a2 = d2[c], a3 = d3[c], a4 = d4[c], a5 = d5[c];
        s[j][c] = 4 * a0 - 5 * a2 + a4;
        s[6 + j][c] = -4 * (a1 + a2) + a3 + a4;
        s[12 + j][c] = 4 * (a1 - a2) - a3 + a4;
        s[18 + j][c] = 2 * (a3 - a1) - a2 + a4;
        s[24 + j][c] = 2 * (a1 - a3) - a2 + a4;
        s[30 + j][c] = 4 * a1 - 5 * a3 + a5;
      }
    }
    for (int k = 0; k < kIn; ++k) {
      const float *r0 = s[6 * k], *r1 = s[6 * k + 1], *r2 = s[6 * k + 2], *r3 = s[6 * k + 3],
                  *r4 = s[6 * k + 4], *r5 = s[6 * k + 5];
      float *o0 = dst[6 * k] + c0, *o1 = dst[6 * k + 1] + c0, *o2 = dst[6 * k + 2] + c0,
            *o3 = dst[6 * k + 3] + c0, *o4 = dst[6 * k + 4] + c0, *o5 = dst[6 * k + 5] + c0;
      for (int c = 0; c < n; ++c) {
        const float a0 = r0[c], a1 = r1[c], a2 = r2[c], a3 = r3[c], a4 = r4[c], a5 = r5[c];
        o0[c] = 4 * a0 - 5 * a2 + a4;
        o1[c] = -4 * (a1 + a2) + a3 + a4;
        o2[c] = 4 * (a1 - a2) - a3 + a4;
        o3[c] = 2 * (a3 - a1) - a2 + a4;
        o4[c] = 2 * (a1 - a3) - a2 + a4;
        o5[c] = 4 * a1 - 5 * a3 + a5;
      }
    }
  }
}

// One output tile from its 36 GEMM rows, plus the bias, through LeakyReLU(slope) (max(v,
// slope v) for a slope in [0, 1]; 1 is the identity): A^T = [1 1 1 1 1 0; 0 1 -1 2 -2 0;
// 0 1 1 4 4 0; 0 1 -1 8 -8 1], down the columns, then along the rows. dst holds the 16
// output pixels' channel rows (a scratch row for those past the image's edge).
AVATAR_WINOGRAD_CLONES void OutputTile(const float* const* src, const float* bias,
                                       float slope, int64_t channels, float* const* dst) {
  alignas(32) float s[kTile * kIn][kChannelChunk];
  for (int64_t c0 = 0; c0 < channels; c0 += kChannelChunk) {
    const int n = static_cast<int>(std::min<int64_t>(kChannelChunk, channels - c0));
    for (int j = 0; j < kIn; ++j) {
      const float *m0 = src[j] + c0, *m1 = src[6 + j] + c0, *m2 = src[12 + j] + c0,
                  *m3 = src[18 + j] + c0, *m4 = src[24 + j] + c0, *m5 = src[30 + j] + c0;
      for (int c = 0; c < n; ++c) {
        const float a0 = m0[c], a5 = m5[c];
        const float s12 = m1[c] + m2[c], d12 = m1[c] - m2[c];
        const float s34 = m3[c] + m4[c], d34 = m3[c] - m4[c];
        s[j][c] = a0 + s12 + s34;
        s[6 + j][c] = d12 + 2 * d34;
        s[12 + j][c] = s12 + 4 * s34;
        s[18 + j][c] = d12 + 8 * d34 + a5;
      }
    }
    const float* b = bias + c0;
    for (int k = 0; k < kTile; ++k) {
      const float *r0 = s[6 * k], *r1 = s[6 * k + 1], *r2 = s[6 * k + 2], *r3 = s[6 * k + 3],
                  *r4 = s[6 * k + 4], *r5 = s[6 * k + 5];
      float *o0 = dst[4 * k] + c0, *o1 = dst[4 * k + 1] + c0, *o2 = dst[4 * k + 2] + c0,
            *o3 = dst[4 * k + 3] + c0;
      for (int c = 0; c < n; ++c) {
        const float a0 = r0[c], a5 = r5[c];
        const float s12 = r1[c] + r2[c], d12 = r1[c] - r2[c];
        const float s34 = r3[c] + r4[c], d34 = r3[c] - r4[c];
        const float v0 = a0 + s12 + s34 + b[c], v1 = d12 + 2 * d34 + b[c];
        const float v2 = s12 + 4 * s34 + b[c], v3 = d12 + 8 * d34 + a5 + b[c];
        o0[c] = std::max(v0, slope * v0);
        o1[c] = std::max(v1, slope * v1);
        o2[c] = std::max(v2, slope * v2);
        o3[c] = std::max(v3, slope * v3);
      }
    }
  }
}

}  // namespace

bool WinogradConv3x3::Applies(const torch::nn::Conv2dImpl& conv) {
  const auto& o = conv.options;
  const auto* padding = c10::get_if<torch::ExpandingArray<2>>(&o.padding());
  return (*o.kernel_size())[0] == 3 && (*o.kernel_size())[1] == 3 && (*o.stride())[0] == 1 &&
         (*o.stride())[1] == 1 && padding != nullptr && (**padding)[0] == 1 &&
         (**padding)[1] == 1 && (*o.dilation())[0] == 1 && (*o.dilation())[1] == 1 &&
         o.groups() == 1;
}

WinogradConv3x3::WinogradConv3x3(const torch::nn::Conv2dImpl& conv) {
  TORCH_CHECK(Applies(conv), "WinogradConv3x3 takes 3x3 stride-1 padding-1 convolutions");
  torch::NoGradGuard no_grad;
  const torch::Tensor w = conv.weight.detach().to(torch::kFloat);  // [OC, C, 3, 3]
  const torch::Tensor g = torch::tensor({1.0f / 4, 0.0f, 0.0f,                     //
                                         -1.0f / 6, -1.0f / 6, -1.0f / 6,          //
                                         -1.0f / 6, 1.0f / 6, -1.0f / 6,           //
                                         1.0f / 24, 1.0f / 12, 1.0f / 6,           //
                                         1.0f / 24, -1.0f / 12, 1.0f / 6,          //
                                         0.0f, 0.0f, 1.0f})
                              .view({kIn, 3});
  // u[i][l][c][o] = sum_jk G[i][j] w[o][c][j][k] G[l][k]
  u_ = torch::einsum("ij,ocjk,lk->ilco", {g, w, g})
           .reshape({kPoints, w.size(1), w.size(0)})
           .contiguous();
  bias_ = conv.bias.defined() ? conv.bias.detach().to(torch::kFloat).contiguous()
                              : torch::zeros({w.size(0)});
}

torch::Tensor WinogradConv3x3::Forward(const torch::Tensor& input, double leaky_slope) const {
  const int64_t channels = u_.size(1), out_channels = u_.size(2);
  TORCH_CHECK(leaky_slope >= 0 && leaky_slope <= 1,
              "WinogradConv3x3: leaky_slope must be in [0, 1], got ", leaky_slope);
  const float slope = static_cast<float>(leaky_slope);
  TORCH_CHECK(input.dim() == 4 && input.size(1) == channels,
              "WinogradConv3x3: expected [N, ", channels, ", H, W], got ", input.sizes());
  // NHWC data (a view when the input is channels-last already).
  const torch::Tensor x = input.to(torch::kFloat).permute({0, 2, 3, 1}).contiguous();
  const int64_t n_images = x.size(0), h = x.size(1), w = x.size(2);
  const int64_t tiles_y = (h + kTile - 1) / kTile, tiles_x = (w + kTile - 1) / kTile;
  const int64_t tiles_per_image = tiles_y * tiles_x, tiles = n_images * tiles_per_image;
  torch::Tensor y = torch::empty({n_images, h, w, out_channels});
  const float* xp = x.data_ptr<float>();
  float* yp = y.data_ptr<float>();
  const float* bp = bias_.data_ptr<float>();
  if (tiles == 0) return y.permute({0, 3, 1, 2});
  // Blocks of equal size up to kMaxTileBlock, so a small layer (one tile per 4x4 image)
  // multiplies no rows of zeros, and at least one per intra-op thread.
  const int64_t blocks =
      std::min<int64_t>(tiles, std::max<int64_t>((tiles + kMaxTileBlock - 1) / kMaxTileBlock,
                                                 at::get_num_threads()));
  const int64_t block_tiles = (tiles + blocks - 1) / blocks;
  at::parallel_for(0, blocks, 1, [&](int64_t first, int64_t last) {
    torch::Tensor v = torch::empty({kPoints, block_tiles, channels});
    torch::Tensor m = torch::empty({kPoints, block_tiles, out_channels});
    float* vp = v.data_ptr<float>();
    const float* mp = m.data_ptr<float>();
    const std::vector<float> zeros(channels, 0.0f);
    std::vector<float> past_edge(out_channels);
    const float* src[kPoints];
    float* dst[kPoints];
    for (int64_t block = first; block < last; ++block) {
      const int64_t t0 = block * block_tiles, count = std::min(block_tiles, tiles - t0);
      for (int64_t t = 0; t < count; ++t) {
        const int64_t tile = t0 + t, image = tile / tiles_per_image;
        const int64_t oy = (tile % tiles_per_image) / tiles_x * kTile;
        const int64_t ox = (tile % tiles_per_image) % tiles_x * kTile;
        for (int i = 0; i < kIn; ++i) {
          for (int j = 0; j < kIn; ++j) {
            const int64_t yy = oy - 1 + i, xx = ox - 1 + j;
            const bool inside = yy >= 0 && yy < h && xx >= 0 && xx < w;
            src[i * kIn + j] =
                inside ? xp + ((image * h + yy) * w + xx) * channels : zeros.data();
            dst[i * kIn + j] = vp + ((i * kIn + j) * block_tiles + t) * channels;
          }
        }
        InputTile(src, channels, dst);
      }
      if (count < block_tiles) {  // the last block's unused rows: zeros, not stale values
        for (int p = 0; p < kPoints; ++p) {
          std::memset(vp + (p * block_tiles + count) * channels, 0,
                      (block_tiles - count) * channels * sizeof(float));
        }
      }
      at::bmm_out(m, v, u_);  // [36, tiles, C] x [36, C, OC]
      for (int64_t t = 0; t < count; ++t) {
        const int64_t tile = t0 + t, image = tile / tiles_per_image;
        const int64_t oy = (tile % tiles_per_image) / tiles_x * kTile;
        const int64_t ox = (tile % tiles_per_image) % tiles_x * kTile;
        for (int p = 0; p < kPoints; ++p) src[p] = mp + (p * block_tiles + t) * out_channels;
        for (int k = 0; k < kTile; ++k) {
          for (int l = 0; l < kTile; ++l) {
            const int64_t yy = oy + k, xx = ox + l;
            dst[k * kTile + l] = yy < h && xx < w
                                     ? yp + ((image * h + yy) * w + xx) * out_channels
                                     : past_edge.data();
          }
        }
        OutputTile(src, bp, slope, out_channels, dst);
      }
    }
  });
  return y.permute({0, 3, 1, 2});
}

}  // namespace avatar::deepfake

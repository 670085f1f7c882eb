// libtorch modules of the deepfake network (internal: includes <torch/torch.h>; the public
// headers are trainer.h and model.h). Layers mirror bench_train.py one for one.
//
// Architecture (DeepFaceLab "DF" style, the family the paper cites as [49]):
//   E:       k x [Conv 5x5 stride 2 + LeakyReLU(0.1)], channels w, 2w, 4w ... <= max,
//            until the side is <= bottleneck_max; flatten; Linear -> latent (no activation).
//   D_A/D_B: Linear latent -> C0 x b x b; k x [Conv 3x3 -> 4c, LeakyReLU(0.1),
//            PixelShuffle(2), residual block (2 x Conv 3x3, LeakyReLU(0.2))]; Conv 1x1 -> 3,
//            + 0.5, linear (clamped to [0, 1] only when converted to images). Two fully separate decoders (no shared weights), as in the paper.
//   G_image: PatchGAN, 3 x [Conv 4x4 stride 2 + LeakyReLU(0.2)] + Conv 3x3 -> 1, sigmoid:
//            one real/fake score per (res/8)^2 patch.
//   G_latent: MLP latent -> h -> h -> 1, sigmoid.
// Why: the dense bottleneck forces a global code (pose/expression) shared by both domains
// rather than a spatial copy of the input, which is what makes D_A(E(I_B)) a translation;
// pixel shuffle upscaling (sub-pixel conv) avoids the checkerboard artefacts of transposed
// convs and is cheaper per output pixel; residual blocks add capacity at each scale without
// widening the channel count, which is what CPU time pays for. No output sigmoid (unlike
// DFL): renders have exactly white/black backgrounds, a sigmoid only reaches them at
// +-infinity, and Adam's coherent early steps drive the pre-activations to ~50 within 50
// steps, where sigmoid'(x) == 0 in float and the decoder dies (measured: D_B stuck at
// 'all white'). A linear output reaches 0 and 1 at finite values. Sigmoid discriminator
// outputs keep the GAN norms of METHOD.md §3 bounded so "D_A maximises" is well posed.
#ifndef AVATAR_COMMON_DEEPFAKE_NETWORKS_H_
#define AVATAR_COMMON_DEEPFAKE_NETWORKS_H_

#include <torch/torch.h>

#include <exception>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/deepfake/options.h"
#include "common/util/torch_util.h"
#include "common/util/cancel.h"

namespace avatar::deepfake {

// Thrown inside a training step (forward between layers, or from a backward hook) when
// the cancel token fires, so a long step stops within one layer's time.
struct StepInterrupted : std::exception {
  const char* what() const noexcept override { return "training step interrupted"; }
};

// Cancellation points for a forward pass. With a null token it does nothing.
class Interrupter {
 public:
  explicit Interrupter(const CancelToken* token = nullptr) : token_(token) {}
  // Throws StepInterrupted if cancelled; if x requires grad, arms a backward hook on it
  // that throws when cancelled, so backward is interruptible at the same granularity.
  void Point(const torch::Tensor& x) const;

 private:
  const CancelToken* token_;
};

// LeakyReLU slopes: after each encoder conv, after each decoder upscale conv, and inside
// and after each residual block. The float forwards and the int8 path both use these.
inline constexpr double kEncoderSlope = 0.1;
inline constexpr double kUpscaleSlope = 0.1;
inline constexpr double kResBlockSlope = 0.2;
// The decoders' linear output is centred on mid-grey: out(x) + kDecoderOffset.
inline constexpr double kDecoderOffset = 0.5;

class EncoderImpl : public torch::nn::Module {
 public:
  explicit EncoderImpl(const ModelOptions& m);
  torch::Tensor forward(torch::Tensor x, const Interrupter& stop = Interrupter());

  // The layers (holders share the modules), for int8 inference (quantized.h), which walks
  // them in forward's order.
  const std::vector<torch::nn::Conv2d>& convs() const { return convs_; }
  torch::nn::Linear fc() const { return fc_; }

 private:
  std::vector<torch::nn::Conv2d> convs_;
  torch::nn::Linear fc_{nullptr};
};
TORCH_MODULE(Encoder);

class ResBlockImpl : public torch::nn::Module {
 public:
  explicit ResBlockImpl(int channels);
  torch::Tensor forward(torch::Tensor x);

  torch::nn::Conv2d c1() const { return c1_; }
  torch::nn::Conv2d c2() const { return c2_; }

 private:
  torch::nn::Conv2d c1_{nullptr}, c2_{nullptr};
};
TORCH_MODULE(ResBlock);

class DecoderImpl : public torch::nn::Module {
 public:
  explicit DecoderImpl(const ModelOptions& m);
  torch::Tensor forward(torch::Tensor z, const Interrupter& stop = Interrupter());

  // The layers and the fc output's shape, for int8 inference (quantized.h).
  int c0() const { return c0_; }
  int side0() const { return side0_; }
  torch::nn::Linear fc() const { return fc_; }
  const std::vector<torch::nn::Conv2d>& ups() const { return ups_; }
  const std::vector<ResBlock>& res() const { return res_; }
  torch::nn::Conv2d out() const { return out_; }

 private:
  int c0_, side0_;
  torch::nn::Linear fc_{nullptr};
  std::vector<torch::nn::Conv2d> ups_;
  std::vector<ResBlock> res_;
  torch::nn::Conv2d out_{nullptr};
};
TORCH_MODULE(Decoder);

class ImageDiscImpl : public torch::nn::Module {
 public:
  explicit ImageDiscImpl(const ModelOptions& m);
  torch::Tensor forward(torch::Tensor x);

 private:
  torch::nn::Conv2d c1_{nullptr}, c2_{nullptr}, c3_{nullptr}, c4_{nullptr};
};
TORCH_MODULE(ImageDisc);

class LatentDiscImpl : public torch::nn::Module {
 public:
  explicit LatentDiscImpl(const ModelOptions& m);
  torch::Tensor forward(torch::Tensor z);

 private:
  torch::nn::Linear l1_{nullptr}, l2_{nullptr}, l3_{nullptr};
};
TORCH_MODULE(LatentDisc);

// All five networks, built from one ModelOptions.
struct Networks {
  explicit Networks(const ModelOptions& m);
  ModelOptions options;
  Encoder encoder;
  Decoder decoder_a, decoder_b;
  ImageDisc image_disc;
  LatentDisc latent_disc;

  std::vector<torch::Tensor> AutoencoderParameters() const;
  // Writes options and weights ("model/..." keys, then E, D_A, D_B, G_image, G_latent).
  void Save(torch::serialize::OutputArchive& archive) const;
};

// Reads the ModelOptions stored by Networks::Save; INVALID_ARGUMENT if absent or bad.
absl::StatusOr<ModelOptions> ReadModelOptions(torch::serialize::InputArchive& archive);
// Loads weights saved by Networks::Save into nets (built from the same options).
void LoadNetworkWeights(torch::serialize::InputArchive& archive, Networks& nets);


}  // namespace avatar::deepfake

#endif  // AVATAR_COMMON_DEEPFAKE_NETWORKS_H_

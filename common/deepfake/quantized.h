// Int8 inference for a trained deepfake network (post-training static quantisation): the
// convolutions of D_A and D_B (and of E, with Int8Options::quantize_encoder) run on
// quantised tensors through libtorch's oneDNN engine, with per-output-channel int8 weights
// and per-tensor uint8 activations whose ranges come from a calibration pass over real
// inputs. The dense layers stay in float (< 1 % of the work); the decoders' 1x1 output
// convolution writes the 8-bit image. The decoders' wide 3x3 convolutions (at least
// Int8Options::winograd_min_channels input channels) run in float through a Winograd kernel
// instead (winograd.h), which is faster there than oneDNN's int8 on AVX2. On this
// project's AVX2 VM the regressor's chain ran 1.5-2.1x faster than in float with every
// decoder convolution in int8 (docs/PERFORMANCE.md, session 16), and the hybrid another
// 1.13x (session 19).
//
// Internal to avatar_deepfake (includes <torch/torch.h>); DeepfakeModel::Int8 is the public
// entry point.
#ifndef AVATAR_COMMON_DEEPFAKE_QUANTIZED_H_
#define AVATAR_COMMON_DEEPFAKE_QUANTIZED_H_

#include <memory>
#include <utility>
#include <vector>

#include <torch/torch.h>

#include "absl/status/statusor.h"
#include "common/deepfake/networks.h"
#include "common/deepfake/options.h"

namespace avatar::deepfake {

// One quantisation point: the range of a float tensor over the calibration pass, then the
// affine uint8 parameters that cover it (zero exactly representable, as the kernels need).
struct QuantPoint {
  float lo = 0.0f;
  float hi = 0.0f;
  bool seen = false;
  bool fixed = false;  // an image point: [0, 1] at 256 levels, not calibrated
  double scale = 1.0;
  int64_t zero_point = 0;

  // Widens [lo, hi] to x's [100 - percentile, percentile] percentiles (100: its min, max).
  void Observe(const torch::Tensor& x, double percentile);
  // Maps [min(lo, 0), max(hi, 0)] onto [0, levels - 1].
  void Finalize(int levels);
};

// E's forward for inference (float): the same layers, the first convolution on NHWC input,
// which oneDNN runs ~5x faster for its three input channels. The caller holds a NoGradGuard.
torch::Tensor EncodeForInference(const EncoderImpl& encoder, const torch::Tensor& images);

class QuantizedNetworks {
 public:
  // Calibrates on `images` (float [N, 3, R, R] in [0, 1], e.g. 64-256 of the frames the
  // model will see): E on them, D_A and D_B on their latents, and E again on both decoders'
  // 8-bit outputs (what a swap-then-encode chain feeds it). FAILED_PRECONDITION when this
  // libtorch has no oneDNN quantised engine; INVALID_ARGUMENT for an empty or misshapen set.
  static absl::StatusOr<std::unique_ptr<QuantizedNetworks>> Calibrate(
      const Networks& nets, const torch::Tensor& images, const Int8Options& options,
      int batch_size = 32);
  // The activation ranges and options, as JSON: FromCalibration rebuilds the same int8
  // networks from it in another process (the regress stage hands it to the solve stage, so
  // the regressor is trained and run on identical embeddings).
  std::string Calibration() const;
  // INVALID_ARGUMENT if the text is not a calibration of this architecture.
  static absl::StatusOr<std::unique_ptr<QuantizedNetworks>> FromCalibration(
      const Networks& nets, const std::string& calibration);
  ~QuantizedNetworks();

  // E(images): float [n, 3, R, R] in [0, 1] -> float [n, latent_dim]. The caller holds a
  // NoGradGuard. Safe to call from several threads at once.
  torch::Tensor Encode(const torch::Tensor& images) const;
  // D_A(z) or D_B(z): float [n, latent_dim] -> float [n, 3, R, R] (unclamped).
  torch::Tensor Decode(bool to_a, const torch::Tensor& z) const;

  struct Net;  // one network's quantised layers and points, in forward order

 private:
  QuantizedNetworks(const Networks& nets, Int8Options options);
  // The float forward over one batch, widening every point's range (and, on the first
  // batch, laying out the points and convolutions).
  void ObserveBatch(const torch::Tensor& images);
  // Finalises the ranges into quantisation parameters and packs the int8 weights.
  absl::Status Pack();
  // The networks that run in int8, by their names in the calibration document.
  std::vector<std::pair<const char*, Net*>> Quantised() const;
  static absl::StatusOr<std::unique_ptr<QuantizedNetworks>> ParseCalibration(
      const Networks& nets, const std::string& calibration);  // may throw json errors

  Networks nets_;  // shares the float modules (dense layers, output conv)
  Int8Options options_;
  std::unique_ptr<Net> encoder_, decoder_a_, decoder_b_;
  int64_t calibration_images_ = 0;
};

}  // namespace avatar::deepfake

#endif  // AVATAR_COMMON_DEEPFAKE_QUANTIZED_H_

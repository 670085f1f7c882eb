// Tensor operations of the deepfake trainer (internal, includes torch): image <-> tensor
// conversion, augmentation, the losses of METHOD.md §3 and the preview grid. Images are
// float RGB tensors in [0, 1], shape [N, 3, H, W]; masks [N, 1, H, W] in [0, 1].
#ifndef AVATAR_COMMON_DEEPFAKE_OPS_H_
#define AVATAR_COMMON_DEEPFAKE_OPS_H_

#include <torch/torch.h>

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/deepfake/options.h"
#include "opencv2/core.hpp"

namespace avatar::deepfake {

// 8-bit BGR/gray/BGRA (or float BGR in [0,1]) Mats -> uint8 RGB tensor [N, 3, res, res],
// resized with area/linear interpolation. INVALID_ARGUMENT names the bad index.
absl::StatusOr<torch::Tensor> ImagesToTensor(const std::vector<cv::Mat>& images, int res,
                                             absl::string_view what);
// Masks (non-zero = face; 8-bit any channels, first used) -> uint8 [N, 1, res, res] in {0,255}
// scale (linear resize, so edges are soft).
absl::StatusOr<torch::Tensor> MasksToTensor(const std::vector<cv::Mat>& masks, int res,
                                            absl::string_view what);
// Float [N, 3, H, W] in [0, 1] -> 8-bit BGR Mats.
std::vector<cv::Mat> TensorToImages(const torch::Tensor& images);

struct Augmented {
  torch::Tensor input;   // warped: what the encoder sees
  torch::Tensor target;  // unwarped (same similarity transform): what the decoder must output
  torch::Tensor mask;    // target-aligned mask, or undefined
};
// Draws, in this order from gen: rotation, scale, shift x, shift y, [flip], warp field,
// brightness, contrast, channel gain (bench_train.py's augment() draws the same).
Augmented Augment(const torch::Tensor& images, const torch::Tensor& masks,
                  const AugmentOptions& options, at::Generator& gen);

// Mean |pred - target| over pixels weighted by mask (1 inside, outside_weight outside);
// plain mean when mask is undefined.
torch::Tensor MaskedL1(const torch::Tensor& pred, const torch::Tensor& target,
                       const torch::Tensor& mask, double outside_weight);
// DSSIM = (1 - SSIM) / 2 with a box window, mask-weighted like MaskedL1.
torch::Tensor MaskedDssim(const torch::Tensor& pred, const torch::Tensor& target,
                          const torch::Tensor& mask, double outside_weight, int window);
// ||value - x|| per GanNorm: mean |value - x| or mean (value - x)^2.
torch::Tensor GanDistance(const torch::Tensor& x, double value, GanNorm norm);
// f = ||G(fake)|| + ||1 - G(real)|| from discriminator outputs: both f_image
// (fake = G_image(D_A(E(I_A))), real = G_image(I_A)) and f_latent (fake =
// G_latent(E(I_B)), real = G_latent(E(I_A))). The discriminator minimises it.
torch::Tensor DiscriminatorObjective(const torch::Tensor& d_fake, const torch::Tensor& d_real,
                                     GanNorm norm);

// Grid image: one row per tensor in rows (each [n, 3, H, W], same n), 8-bit BGR.
cv::Mat PreviewGrid(const std::vector<torch::Tensor>& rows);

}  // namespace avatar::deepfake

#endif  // AVATAR_COMMON_DEEPFAKE_OPS_H_

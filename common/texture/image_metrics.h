// Masked image-quality metrics (PSNR, SSIM) for comparing textures and renders, used by the
// evaluation command and the texture tests.
#ifndef AVATAR_COMMON_TEXTURE_IMAGE_METRICS_H_
#define AVATAR_COMMON_TEXTURE_IMAGE_METRICS_H_

#include <opencv2/core.hpp>

#include "absl/status/statusor.h"

namespace avatar::texture {

// Both metrics take two images of the same size and type, either 8-bit (CV_8UC1/CV_8UC3,
// peak value 255) or float (CV_32FC1/CV_32FC3, peak value 1.0: floats are taken as [0, 1]),
// and a CV_8U mask of the same size (nonzero = counted; an empty mask counts every pixel).
// Channel order does not matter (both images must use the same one).
// INVALID_ARGUMENT on mismatched sizes/types, an unsupported type or an empty mask region.

// PSNR in dB over the masked pixels, all channels pooled: 10 log10(peak^2 / MSE).
// Identical images give +infinity.
absl::StatusOr<double> MaskedPsnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask = {});

// SSIM (Wang et al. 2004) with an 11x11 Gaussian window, sigma 1.5, K1 = 0.01, K2 = 0.03,
// per channel (not on luma), averaged over channels, then the mean of the SSIM map over
// masked pixels. The windows are restricted to the mask (Gaussian-weighted statistics over
// masked pixels only), so what lies outside the mask never changes the score.
// Identical images give 1.
absl::StatusOr<double> MaskedSsim(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask = {});

}  // namespace avatar::texture

#endif  // AVATAR_COMMON_TEXTURE_IMAGE_METRICS_H_

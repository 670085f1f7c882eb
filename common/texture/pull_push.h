// Pull-push hole filling for textures: every texel gets a colour smoothly interpolated from
// the texels that have data (Gortler et al. 1996 style pyramid), so mipmaps and bilinear
// lookups at chart borders never pull in black.
#ifndef AVATAR_COMMON_TEXTURE_PULL_PUSH_H_
#define AVATAR_COMMON_TEXTURE_PULL_PUSH_H_

#include <opencv2/core.hpp>

#include "absl/status/statusor.h"

namespace avatar::texture {

// color: CV_32FC3; confidence_or_valid: CV_32F (> 0 = data, e.g. TextureEstimate confidence)
// or CV_8U (nonzero = data), same size. Returns CV_32FC3 with no NaN and no hole: texels with
// data keep their values exactly; the others get the pyramid interpolation of the data
// (a convex combination of data colours). INVALID_ARGUMENT on bad types/sizes or when no
// texel has data.
absl::StatusOr<cv::Mat> PullPushFill(const cv::Mat& color, const cv::Mat& confidence_or_valid);

}  // namespace avatar::texture

#endif  // AVATAR_COMMON_TEXTURE_PULL_PUSH_H_

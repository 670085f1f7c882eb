// Conversions between OpenCV's 8-bit BGR images (video frames, PNG textures) and the
// renderer's linear-float RGB types, values copied as they are (no colour management).
#ifndef AVATAR_COMMON_TEXTURE_TEXTURE_IMAGE_H_
#define AVATAR_COMMON_TEXTURE_TEXTURE_IMAGE_H_

#include <opencv2/core.hpp>

#include "absl/status/statusor.h"
#include "common/render/image.h"
#include "common/render/render_mesh.h"

namespace avatar::texture {

// An 8-bit BGR image as a renderer texture (RGB floats = value / 255). INVALID_ARGUMENT for
// another type or an empty image.
absl::StatusOr<render::Texture> TextureFromBgr8(const cv::Mat& bgr8);

// A renderer colour output (3 channels, RGB floats in [0, 1]) as 8-bit BGR, rounded.
cv::Mat Bgr8FromRgb(const render::ImageF& rgb);

}  // namespace avatar::texture

#endif  // AVATAR_COMMON_TEXTURE_TEXTURE_IMAGE_H_

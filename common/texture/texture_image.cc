#include "common/texture/texture_image.h"

namespace avatar::texture {

absl::StatusOr<render::Texture> TextureFromBgr8(const cv::Mat& bgr8) {
  if (bgr8.empty() || bgr8.type() != CV_8UC3) {
    return absl::InvalidArgumentError("texture must be a non-empty 8-bit BGR image");
  }
  render::Texture t;
  t.width = bgr8.cols;
  t.height = bgr8.rows;
  t.rgb.resize(static_cast<size_t>(t.width) * t.height * 3);
  for (int y = 0; y < t.height; ++y) {
    for (int x = 0; x < t.width; ++x) {
      const cv::Vec3b p = bgr8.at<cv::Vec3b>(y, x);
      float* o = &t.rgb[(static_cast<size_t>(y) * t.width + x) * 3];
      o[0] = p[2] / 255.f;
      o[1] = p[1] / 255.f;
      o[2] = p[0] / 255.f;
    }
  }
  return t;
}

cv::Mat Bgr8FromRgb(const render::ImageF& rgb) {
  cv::Mat out(rgb.height, rgb.width, CV_8UC3);
  for (int y = 0; y < rgb.height; ++y) {
    for (int x = 0; x < rgb.width; ++x) {
      const float* c = rgb.at(x, y);
      out.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uint8_t>(c[2] * 255.f + 0.5f),
                                          cv::saturate_cast<uint8_t>(c[1] * 255.f + 0.5f),
                                          cv::saturate_cast<uint8_t>(c[0] * 255.f + 0.5f));
    }
  }
  return out;
}

}  // namespace avatar::texture

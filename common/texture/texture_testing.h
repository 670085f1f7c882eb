// Test and benchmark support (not part of the product library): a procedural ground-truth
// texture and views of the template head rendered with it, as the photon inputs that the
// appearance service would pass (8-bit BGR colour, UV image, valid mask, chart per pixel).
#ifndef AVATAR_COMMON_TEXTURE_TEXTURE_TESTING_H_
#define AVATAR_COMMON_TEXTURE_TEXTURE_TESTING_H_

#include <vector>

#include <opencv2/core.hpp>

#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"
#include "common/render/render_mesh.h"

namespace avatar::texture::testing {

// Smooth colour gradients plus a few mid-frequency stripes (8-12 periods per texture),
// sampled at the texel centres of a size x size texture, linear RGB in [0, 1].
render::Texture ProceduralTexture(int size);
// The same texture as a CV_32FC3 BGR image (the photon colour order).
cv::Mat TextureToBgr(const render::Texture& texture);

struct SyntheticView {
  cv::Mat color;  // CV_8UC3 BGR
  cv::Mat uv;     // CV_32FC2
  cv::Mat valid;  // CV_8U
  cv::Mat chart;  // CV_8U, from the triangle ids
  double yaw_deg = 0, pitch_deg = 0;  // the turntable view
};

struct SyntheticViewOptions {
  int count = 20;            // pitch x yaw grid (render::TurntableGrid)
  int resolution = 256;      // square images
  double yaw_max_deg = 60;   // yaw in [-yaw_max, yaw_max]
  double pitch_max_deg = 20;
  bool lit = false;          // false: ambient 1, diffuse 0 (colour = texture)
};

absl::StatusOr<std::vector<SyntheticView>> RenderSyntheticViews(
    const head::HeadMesh& head, const render::Texture& texture, const SyntheticViewOptions& options);

}  // namespace avatar::texture::testing

#endif  // AVATAR_COMMON_TEXTURE_TEXTURE_TESTING_H_

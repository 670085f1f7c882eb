// Photons for texture gathering (METHOD.md §5 steps 5-6): every valid pixel of a view is a
// photon carrying its colour to the UV position the renderer saw there, tagged with the
// UV chart it belongs to so gathering never mixes charts.
#ifndef AVATAR_COMMON_TEXTURE_PHOTON_MAP_H_
#define AVATAR_COMMON_TEXTURE_PHOTON_MAP_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace avatar::texture {

inline constexpr uint8_t kNoChart = 255;

struct Photon {
  Eigen::Vector2f uv = Eigen::Vector2f::Zero();  // glTF UV units: (0,0) top-left, v down
  // Same space and channel order as the source pixels (8-bit BGR / 255, or the CV_32FC3
  // values as given); no gamma conversion.
  Eigen::Vector3f color = Eigen::Vector3f::Zero();
  float weight = 1.f;  // > 0
  uint8_t chart = 0;   // != kNoChart
};

struct PhotonMap {
  std::vector<Photon> photons;
  size_t size() const { return photons.size(); }
  bool empty() const { return photons.empty(); }
};

// How much a view's pixels count, and which of them to trust.
struct ViewWeighting {
  float view_weight = 1.f;  // multiplies every photon of the view (> 0)
  // Optional CV_32F image of the view's size (e.g. cos of the view angle, from the caller);
  // empty: 1 everywhere. Pixels with weight <= 0 (or NaN) make no photon.
  cv::Mat pixel_weight;
  // Erode the valid mask by this many pixels (square kernel): silhouette pixels mix surface
  // and background colour and their uv is extrapolated. 0 disables.
  int erode_px = 1;
  // Erode each chart's pixels separately, so pixels on a chart seam in the image (whose
  // antialiased colour blends two charts' texels) are dropped too.
  bool erode_chart_borders = true;
  absl::Status Validate() const;
};

class PhotonMapBuilder {
 public:
  // color: CV_8UC3 (BGR, divided by 255) or CV_32FC3 (taken as is); uv: CV_32FC2 in glTF
  // units; valid: CV_8U, nonzero = use; chart: CV_8U chart id per pixel, kNoChart = none.
  // All the same size. Returns the number of photons added. INVALID_ARGUMENT on bad input
  // (nothing is added then).
  absl::StatusOr<int64_t> AddView(const cv::Mat& color, const cv::Mat& uv, const cv::Mat& valid,
                                  const cv::Mat& chart, const ViewWeighting& weighting = {});
  // Adds one photon (tests, or callers with their own sampling). INVALID_ARGUMENT for a
  // non-positive weight, kNoChart or non-finite values.
  absl::Status AddPhoton(const Photon& photon);

  const PhotonMap& map() const { return map_; }
  // Hands the photons over and leaves the builder empty.
  PhotonMap Release();

 private:
  PhotonMap map_;
};

// Chart id per pixel from a triangle id image (CV_32S, < 0 = background) and the chart of
// each triangle (e.g. ChartOfTriangle in charts.h). INVALID_ARGUMENT on a wrong type or an
// id out of range.
absl::StatusOr<cv::Mat> ChartImageFromTriangleIds(const cv::Mat& triangle_id,
                                                  const std::vector<uint8_t>& chart_of_triangle);

}  // namespace avatar::texture

#endif  // AVATAR_COMMON_TEXTURE_PHOTON_MAP_H_

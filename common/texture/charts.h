// UV charts of the head atlas for texturing: which chart each triangle belongs to, and a
// per-texel chart image conservative enough for bilinear lookups, so gathering and filling
// never mix the face rect, the scalp/neck disc and the tongue rect.
#ifndef AVATAR_COMMON_TEXTURE_CHARTS_H_
#define AVATAR_COMMON_TEXTURE_CHARTS_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"
#include "common/texture/photon_map.h"

namespace avatar::texture {

// Chart ids of the head atlas (head_mesh.h).
inline constexpr uint8_t kFaceChart = 0;    // kFaceUvRect: face, eyes, mouth interior
inline constexpr uint8_t kScalpChart = 1;   // the scalp + neck polar disc
inline constexpr uint8_t kTongueChart = 2;  // kTongueUvRect

// Chart per triangle from the mesh's triangle parts. INVALID_ARGUMENT when
// triangle_part does not match the triangle count.
absl::StatusOr<std::vector<uint8_t>> ChartOfTriangle(const head::HeadMesh& mesh);

struct ChartRasterOptions {
  // Extra texels grown into free space around every chart after the conservative
  // rasterisation (which already covers every texel a bilinear lookup inside a triangle
  // touches); lets mipmaps/filters near chart borders find same-chart data.
  int dilate_texels = 1;
  absl::Status Validate() const;
};

// CV_8U size x size image: chart id per texel, kNoChart outside every chart. A texel is
// covered when any point of a triangle is within (Chebyshev) 1 texel of its centre, i.e. when
// a bilinear lookup at that point reads it; then dilate_texels rings are added in free space
// only. Where two charts claim a texel, the one whose triangle contains the texel centre
// wins, else the lower chart id. INVALID_ARGUMENT on bad sizes or indices.
absl::StatusOr<cv::Mat> RasterizeCharts(const Eigen::Matrix2Xf& uvs,
                                        const Eigen::Matrix3Xi& triangles,
                                        const std::vector<uint8_t>& chart_of_triangle, int size,
                                        const ChartRasterOptions& options = {});

}  // namespace avatar::texture

#endif  // AVATAR_COMMON_TEXTURE_CHARTS_H_

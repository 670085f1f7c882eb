// Chart assignment and conservative per-texel chart rasterisation.
#include "common/texture/charts.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace avatar::texture {
namespace {

constexpr uint8_t kCentreInside = 0;  // priorities: lower wins
constexpr uint8_t kTouched = 1;
constexpr uint8_t kDilated = 2;
constexpr uint8_t kFree = 255;

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& p) {
  return (b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x());
}

// Does the open square of half-size h around c overlap the triangle? (separating axes)
bool SquareOverlapsTriangle(const Eigen::Vector2d& c, double h, const Eigen::Vector2d p[3]) {
  for (int d = 0; d < 2; ++d) {
    const double lo = std::min({p[0][d], p[1][d], p[2][d]});
    const double hi = std::max({p[0][d], p[1][d], p[2][d]});
    if (hi <= c[d] - h || lo >= c[d] + h) return false;
  }
  for (int e = 0; e < 3; ++e) {
    const Eigen::Vector2d edge = p[(e + 1) % 3] - p[e];
    const Eigen::Vector2d nrm(-edge.y(), edge.x());
    double lo = nrm.dot(p[0]), hi = lo;
    for (int k = 1; k < 3; ++k) {
      const double v = nrm.dot(p[k]);
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
    const double centre = nrm.dot(c), extent = h * (std::abs(nrm.x()) + std::abs(nrm.y()));
    if (hi <= centre - extent || lo >= centre + extent) return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<std::vector<uint8_t>> ChartOfTriangle(const head::HeadMesh& mesh) {
  if (static_cast<int>(mesh.triangle_part.size()) != mesh.num_triangles()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ChartOfTriangle: mesh has ", mesh.num_triangles(), " triangles but ",
        mesh.triangle_part.size(), " triangle parts"));
  }
  std::vector<uint8_t> out(mesh.triangle_part.size(), kNoChart);
  for (size_t t = 0; t < out.size(); ++t) {
    switch (mesh.triangle_part[t]) {
      case head::Part::kFace:
      case head::Part::kEyeLeft:
      case head::Part::kEyeRight:
      case head::Part::kMouthInterior:
        out[t] = kFaceChart;
        break;
      case head::Part::kScalp:
      case head::Part::kNeck:
        out[t] = kScalpChart;
        break;
      case head::Part::kTongue:
        out[t] = kTongueChart;
        break;
    }
  }
  return out;
}

absl::Status ChartRasterOptions::Validate() const {
  if (dilate_texels < 0 || dilate_texels > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat("ChartRasterOptions.dilate_texels must be in [0, 64], got ", dilate_texels));
  }
  return absl::OkStatus();
}

absl::StatusOr<cv::Mat> RasterizeCharts(const Eigen::Matrix2Xf& uvs,
                                        const Eigen::Matrix3Xi& triangles,
                                        const std::vector<uint8_t>& chart_of_triangle, int size,
                                        const ChartRasterOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (size < 1 || size > 16384) {
    return absl::InvalidArgumentError(absl::StrCat("RasterizeCharts: size must be in [1, 16384], got ", size));
  }
  if (static_cast<Eigen::Index>(chart_of_triangle.size()) != triangles.cols()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "RasterizeCharts: ", triangles.cols(), " triangles but ", chart_of_triangle.size(),
        " chart ids"));
  }
  if (triangles.size() > 0 && (triangles.minCoeff() < 0 || triangles.maxCoeff() >= uvs.cols())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "RasterizeCharts: a triangle index is outside [0, ", uvs.cols(), ") (uvs per vertex)"));
  }
  if (!uvs.allFinite()) return absl::InvalidArgumentError("RasterizeCharts: uvs must be finite");

  cv::Mat chart(size, size, CV_8UC1, cv::Scalar(kNoChart));
  cv::Mat prio(size, size, CV_8UC1, cv::Scalar(kFree));
  for (Eigen::Index t = 0; t < triangles.cols(); ++t) {
    const uint8_t c = chart_of_triangle[t];
    if (c == kNoChart) continue;
    Eigen::Vector2d p[3];
    for (int k = 0; k < 3; ++k) {
      p[k] = uvs.col(triangles(k, t)).cast<double>() * size - Eigen::Vector2d(0.5, 0.5);
    }
    const double area = Cross(p[0], p[1], p[2]);
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({p[0].x(), p[1].x(), p[2].x()}))) - 1);
    const int x1 = std::min(size - 1, static_cast<int>(std::ceil(std::max({p[0].x(), p[1].x(), p[2].x()}))) + 1);
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({p[0].y(), p[1].y(), p[2].y()}))) - 1);
    const int y1 = std::min(size - 1, static_cast<int>(std::ceil(std::max({p[0].y(), p[1].y(), p[2].y()}))) + 1);
    for (int y = y0; y <= y1; ++y) {
      uint8_t* crow = chart.ptr<uint8_t>(y);
      uint8_t* prow = prio.ptr<uint8_t>(y);
      for (int x = x0; x <= x1; ++x) {
        const Eigen::Vector2d q(x, y);
        uint8_t level = kFree;
        if (area != 0) {
          const double s = area > 0 ? 1.0 : -1.0;
          if (s * Cross(p[0], p[1], q) >= 0 && s * Cross(p[1], p[2], q) >= 0 &&
              s * Cross(p[2], p[0], q) >= 0) {
            level = kCentreInside;
          }
        }
        // Bilinear reads at a point reach texels whose centre is < 1 texel away per axis.
        if (level == kFree && SquareOverlapsTriangle(q, 1.0, p)) level = kTouched;
        if (level == kFree) continue;
        if (level < prow[x] || (level == prow[x] && c < crow[x])) {
          prow[x] = level;
          crow[x] = c;
        }
      }
    }
  }
  // Grow into free space only: chart interiors are never changed.
  for (int pass = 0; pass < options.dilate_texels; ++pass) {
    const cv::Mat prev = chart.clone();
    for (int y = 0; y < size; ++y) {
      uint8_t* crow = chart.ptr<uint8_t>(y);
      uint8_t* prow = prio.ptr<uint8_t>(y);
      for (int x = 0; x < size; ++x) {
        if (prow[x] != kFree) continue;
        uint8_t best = kNoChart;
        for (int dy = -1; dy <= 1; ++dy) {
          const int yy = y + dy;
          if (yy < 0 || yy >= size) continue;
          const uint8_t* r = prev.ptr<uint8_t>(yy);
          for (int dx = -1; dx <= 1; ++dx) {
            const int xx = x + dx;
            if (xx >= 0 && xx < size) best = std::min(best, r[xx]);
          }
        }
        if (best != kNoChart) {
          crow[x] = best;
          prow[x] = kDilated;
        }
      }
    }
  }
  return chart;
}

}  // namespace avatar::texture

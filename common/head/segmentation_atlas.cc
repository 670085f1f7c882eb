#include "common/head/segmentation_atlas.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace avatar::head {

absl::StatusOr<AtlasImage> SegmentationAtlas(const HeadMesh& mesh, int size_px, int gutter_px) {
  if (size_px < 16 || size_px > 8192) {
    return absl::InvalidArgumentError(absl::StrCat("atlas size must be in [16, 8192], got ", size_px));
  }
  if (gutter_px < 0 || gutter_px > 64) {
    return absl::InvalidArgumentError(absl::StrCat("gutter must be in [0, 64], got ", gutter_px));
  }
  if (mesh.triangle_region.size() != static_cast<size_t>(mesh.num_triangles())) {
    return absl::InvalidArgumentError("mesh has no triangle regions (use LoadTemplateHead)");
  }
  const int n = size_px;
  // Region index + 1 per texel; 0 = empty.
  std::vector<uint8_t> label(static_cast<size_t>(n) * n, 0);
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    Eigen::Vector2f p[3];
    for (int k = 0; k < 3; ++k) p[k] = mesh.uvs.col(mesh.triangles(k, t)) * static_cast<float>(n);
    const float area = (p[1] - p[0]).x() * (p[2] - p[0]).y() - (p[2] - p[0]).x() * (p[1] - p[0]).y();
    if (std::abs(area) < 1e-12f) continue;
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({p[0].x(), p[1].x(), p[2].x()}))));
    const int x1 = std::min(n - 1, static_cast<int>(std::ceil(std::max({p[0].x(), p[1].x(), p[2].x()}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({p[0].y(), p[1].y(), p[2].y()}))));
    const int y1 = std::min(n - 1, static_cast<int>(std::ceil(std::max({p[0].y(), p[1].y(), p[2].y()}))));
    const uint8_t value = static_cast<uint8_t>(mesh.triangle_region[t]) + 1;
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        const Eigen::Vector2f c(x + 0.5f, y + 0.5f);
        bool inside = true;
        for (int k = 0; k < 3 && inside; ++k) {
          const Eigen::Vector2f a = p[(k + 1) % 3] - c, b = p[(k + 2) % 3] - c;
          inside = (a.x() * b.y() - b.x() * a.y()) / area >= 0.f;
        }
        if (inside) label[static_cast<size_t>(y) * n + x] = value;
      }
    }
  }
  // Gutter: each pass copies a labelled 4-neighbour into empty texels.
  for (int pass = 0; pass < gutter_px; ++pass) {
    std::vector<uint8_t> next = label;
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) {
        if (label[static_cast<size_t>(y) * n + x] != 0) continue;
        const int dx[4] = {1, -1, 0, 0}, dy[4] = {0, 0, 1, -1};
        for (int k = 0; k < 4; ++k) {
          const int xx = x + dx[k], yy = y + dy[k];
          if (xx < 0 || yy < 0 || xx >= n || yy >= n) continue;
          const uint8_t l = label[static_cast<size_t>(yy) * n + xx];
          if (l != 0) { next[static_cast<size_t>(y) * n + x] = l; break; }
        }
      }
    }
    label.swap(next);
  }
  AtlasImage img;
  img.width = img.height = n;
  img.rgb.assign(static_cast<size_t>(n) * n * 3, 0);
  for (size_t i = 0; i < label.size(); ++i) {
    if (label[i] == 0) continue;
    const auto c = RegionColor(static_cast<Region>(label[i] - 1));
    for (int k = 0; k < 3; ++k) img.rgb[i * 3 + k] = c[k];
  }
  return img;
}

}  // namespace avatar::head

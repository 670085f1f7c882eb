// Procedural texture and synthetic head views for texture tests and benchmarks.
#include "common/texture/texture_testing.h"

#include <cmath>

#include "common/render/renderer.h"
#include "common/render/turntable.h"
#include "common/texture/charts.h"
#include "common/texture/photon_map.h"

namespace avatar::texture::testing {
namespace {
constexpr double kTwoPi = 6.283185307179586;
}

render::Texture ProceduralTexture(int size) {
  render::Texture t;
  t.width = t.height = size;
  t.rgb.resize(static_cast<size_t>(size) * size * 3);
  for (int j = 0; j < size; ++j) {
    for (int i = 0; i < size; ++i) {
      const double u = (i + 0.5) / size, v = (j + 0.5) / size;
      float* p = &t.rgb[(static_cast<size_t>(j) * size + i) * 3];
      p[0] = static_cast<float>(0.25 + 0.5 * u + 0.08 * std::sin(kTwoPi * 8 * v));
      p[1] = static_cast<float>(0.3 + 0.4 * v + 0.08 * std::sin(kTwoPi * 8 * (u + v)));
      p[2] = static_cast<float>(0.5 + 0.25 * std::sin(kTwoPi * 1.5 * u) * std::cos(kTwoPi * 1.5 * v) +
                                0.06 * std::sin(kTwoPi * 12 * u));
    }
  }
  return t;
}

cv::Mat TextureToBgr(const render::Texture& texture) {
  cv::Mat out(texture.height, texture.width, CV_32FC3);
  for (int j = 0; j < texture.height; ++j) {
    for (int i = 0; i < texture.width; ++i) {
      const float* p = &texture.rgb[(static_cast<size_t>(j) * texture.width + i) * 3];
      out.at<cv::Vec3f>(j, i) = {p[2], p[1], p[0]};
    }
  }
  return out;
}

absl::StatusOr<std::vector<SyntheticView>> RenderSyntheticViews(
    const head::HeadMesh& head, const render::Texture& texture, const SyntheticViewOptions& options) {
  absl::StatusOr<render::TurntableScene> scene = render::HeadTurntableScene(head, nullptr, &texture);
  if (!scene.ok()) return scene.status();
  absl::StatusOr<std::vector<uint8_t>> charts = ChartOfTriangle(head);
  if (!charts.ok()) return charts.status();
  render::TurntableOptions to;
  to.count = options.count;
  to.resolution = options.resolution;
  to.yaw_min_deg = -options.yaw_max_deg;
  to.yaw_max_deg = options.yaw_max_deg;
  to.pitch_min_deg = -options.pitch_max_deg;
  to.pitch_max_deg = options.pitch_max_deg;
  render::RenderOptions ro;
  if (!options.lit) {
    ro.ambient = 1.f;
    ro.diffuse = 0.f;
  }
  ro.output_segmentation = false;
  ro.output_depth = false;
  ro.output_normals = false;
  render::Renderer renderer;
  render::RenderOutputs out;
  std::vector<SyntheticView> views;
  for (const render::TurntableView& tv : render::TurntableGrid(to)) {
    const render::Camera cam = render::TurntableCamera(*scene, to, tv);
    absl::Status s = renderer.Render(scene->mesh, cam, &texture, nullptr, ro, {}, &out);
    if (!s.ok()) return s;
    const int w = out.color.width, h = out.color.height;
    SyntheticView v;
    v.color.create(h, w, CV_8UC3);
    v.uv.create(h, w, CV_32FC2);
    v.valid.create(h, w, CV_8UC1);
    cv::Mat tri(h, w, CV_32SC1);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const float* c = out.color.at(x, y);
        cv::Vec3b& o = v.color.at<cv::Vec3b>(y, x);
        for (int k = 0; k < 3; ++k) {
          o[2 - k] = cv::saturate_cast<uint8_t>(std::lround(c[k] * 255.f));
        }
        const float* uv = out.uv.at(x, y);
        v.uv.at<cv::Vec2f>(y, x) = {uv[0], uv[1]};
        v.valid.at<uint8_t>(y, x) = *out.uv_mask.at(x, y);
        tri.at<int32_t>(y, x) = *out.triangle_id.at(x, y);
      }
    }
    absl::StatusOr<cv::Mat> chart = ChartImageFromTriangleIds(tri, *charts);
    if (!chart.ok()) return chart.status();
    v.chart = *std::move(chart);
    v.yaw_deg = tv.yaw_deg;
    v.pitch_deg = tv.pitch_deg;
    views.push_back(std::move(v));
  }
  return views;
}

}  // namespace avatar::texture::testing

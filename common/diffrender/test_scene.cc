#include "common/diffrender/test_scene.h"

#include <memory>
#include <vector>

#include "common/head/template_head.h"
#include "common/render/render_mesh.h"
#include "common/render/renderer.h"

namespace avatar::diffrender::testing {

absl::StatusOr<const Scene*> GetScene() {
  static absl::StatusOr<std::unique_ptr<Scene>>* const kScene = [] {
    auto* s = new absl::StatusOr<std::unique_ptr<Scene>>();
    auto mesh = head::LoadTemplateHead();
    if (!mesh.ok()) {
      *s = mesh.status();
      return s;
    }
    auto rig = rig::BuildArkitRig(*mesh);
    if (!rig.ok()) {
      *s = rig.status();
      return s;
    }
    auto scene = std::make_unique<Scene>();
    scene->mesh = *std::move(mesh);
    scene->rig = *std::move(rig);
    *s = std::move(scene);
    return s;
  }();
  if (!kScene->ok()) return kScene->status();
  return kScene->value().get();
}

render::Camera FaceCamera(int size) {
  const Eigen::Vector3d target(0, -0.01, 0.02);
  return render::Camera::FromFov(
      size, size, 20.0,
      render::LookAt(target + Eigen::Vector3d(0, 0, 0.6), target, Eigen::Vector3d(0, 1, 0)));
}

absl::StatusOr<render::ImageF> HardSegRender(const Scene& scene, const render::Camera& camera,
                                             const PoseParams& pose,
                                             const Eigen::VectorXf& weights, int supersampling) {
  render::RenderMesh rm;
  Eigen::Matrix3Xf posed;
  const Eigen::Isometry3f world_from_head = WorldFromHead(pose).cast<float>();
  if (auto s = rig::EvaluatePosed(scene.rig, weights, world_from_head, &posed); !s.ok()) {
    return s;
  }
  rm.positions = posed;
  rm.triangles = scene.mesh.triangles;
  rm.triangle_region.reserve(scene.mesh.triangle_region.size());
  for (head::Region r : scene.mesh.triangle_region) rm.triangle_region.push_back(static_cast<uint8_t>(r));
  std::vector<Eigen::Vector3f> colors;
  for (int r = 0; r < head::kNumRegions; ++r) {
    const auto c = head::RegionColor(static_cast<head::Region>(r));
    colors.emplace_back(c[0] / 255.f, c[1] / 255.f, c[2] / 255.f);
  }
  render::RenderOptions ro;
  ro.supersampling = supersampling;
  ro.output_color = ro.output_uv = ro.output_depth = ro.output_normals = false;
  ro.output_triangle_ids = false;
  auto out = render::Render(rm, camera, nullptr, &colors, ro);
  if (!out.ok()) return out.status();
  return std::move(out->segmentation);
}

}  // namespace avatar::diffrender::testing

#include "common/render/turntable.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/head/landmarks68.h"
#include "common/util/status_macros.h"

namespace avatar::render {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

// Head frame (Y up, +Z toward the viewer) to renderer camera axes (y down, +z forward).
// Its own inverse.
const Eigen::Matrix3d& HeadToCamAxes() {
  static const Eigen::Matrix3d f = Eigen::Vector3d(1, -1, -1).asDiagonal();
  return f;
}

Eigen::Matrix3d ViewRotation(const TurntableView& view) {
  const Eigen::Matrix3d head_rot =
      (Eigen::AngleAxisd(-view.pitch_deg * kDegToRad, Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(view.yaw_deg * kDegToRad, Eigen::Vector3d::UnitY()))
          .toRotationMatrix();
  return HeadToCamAxes() * head_rot;
}

double SceneRadius(const TurntableScene& scene) {
  if (scene.radius_m > 0) return scene.radius_m;
  double r2 = 0;
  for (int v = 0; v < scene.mesh.num_vertices(); ++v) {
    r2 = std::max(r2, (scene.mesh.positions.col(v).cast<double>() - scene.look_at_head)
                          .squaredNorm());
  }
  return std::sqrt(r2);
}

}  // namespace

absl::Status TurntableOptions::Validate() const {
  if (count < 1 || count > 100000) {
    return absl::InvalidArgumentError(
        absl::StrFormat("turntable count must be in 1..100000, got %d", count));
  }
  if (!(pitch_min_deg <= pitch_max_deg) || pitch_min_deg < -89 || pitch_max_deg > 89) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "turntable pitch range [%g, %g] must be ordered and within [-89, 89] degrees",
        pitch_min_deg, pitch_max_deg));
  }
  if (!(yaw_min_deg <= yaw_max_deg) || yaw_min_deg < -180 || yaw_max_deg > 180) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "turntable yaw range [%g, %g] must be ordered and within [-180, 180] degrees",
        yaw_min_deg, yaw_max_deg));
  }
  if (resolution < 8 || resolution > 4096) {
    return absl::InvalidArgumentError(
        absl::StrFormat("turntable resolution must be in 8..4096, got %d", resolution));
  }
  if (!(fov_x_deg > 1 && fov_x_deg < 120)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("turntable fov_x_deg must be in (1, 120), got %g", fov_x_deg));
  }
  if (!(fill > 0 && fill <= 2)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("turntable fill must be in (0, 2], got %g", fill));
  }
  return render.Validate();
}

std::vector<TurntableView> TurntableGrid(const TurntableOptions& o) {
  const double pitch_range = o.pitch_max_deg - o.pitch_min_deg;
  const double yaw_range = o.yaw_max_deg - o.yaw_min_deg;
  const int count = std::max(1, o.count);
  int n_pitch = 1, n_yaw = count;
  if (pitch_range <= 0) {
    n_pitch = 1;
    n_yaw = count;
  } else if (yaw_range <= 0) {
    n_pitch = count;
    n_yaw = 1;
  } else {
    // Square cells: n_yaw / n_pitch ~ yaw_range / pitch_range.
    const double aspect = yaw_range / pitch_range;
    const double ideal = std::sqrt(count / aspect);
    double best_err = 1e9;
    for (int p = 1; p <= count; ++p) {
      if (count % p) continue;
      const double err = std::abs(std::log(p / ideal));
      if (err < best_err) {
        best_err = err;
        n_pitch = p;
      }
    }
    n_yaw = count / n_pitch;
    if (best_err > std::log(2.0)) {  // e.g. a prime count: use a larger near-square grid
      n_pitch = std::max(1, static_cast<int>(std::lround(ideal)));
      n_yaw = (count + n_pitch - 1) / n_pitch;
    }
  }
  auto at = [](double lo, double hi, int i, int n) {
    return n == 1 ? 0.5 * (lo + hi) : lo + (hi - lo) * i / (n - 1);
  };
  std::vector<TurntableView> grid;
  grid.reserve(static_cast<size_t>(n_pitch) * n_yaw);
  for (int p = 0; p < n_pitch; ++p) {
    for (int y = 0; y < n_yaw; ++y) {
      grid.push_back({at(o.yaw_min_deg, o.yaw_max_deg, y, n_yaw),
                      at(o.pitch_min_deg, o.pitch_max_deg, p, n_pitch)});
    }
  }
  if (static_cast<int>(grid.size()) == count) return grid;
  std::vector<TurntableView> views(count);
  for (int i = 0; i < count; ++i) {
    views[i] = grid[static_cast<size_t>(i) * grid.size() / count];
  }
  return views;
}

Camera TurntableCamera(const TurntableScene& scene, const TurntableOptions& o,
                       const TurntableView& view) {
  const double radius = SceneRadius(scene);
  const double half_fov = 0.5 * o.fov_x_deg * kDegToRad;
  // The sphere's projected radius f * r / d covers fill * width / 2.
  const double distance = std::max(radius / (o.fill * std::tan(half_fov)), 1.05 * radius);
  Eigen::Isometry3d cam_from_head = Eigen::Isometry3d::Identity();
  cam_from_head.linear() = ViewRotation(view);
  cam_from_head.translation() =
      Eigen::Vector3d(0, 0, distance) - cam_from_head.linear() * scene.look_at_head;
  Camera cam = Camera::FromFov(o.resolution, o.resolution, o.fov_x_deg, cam_from_head);
  cam.near_m = std::max(1e-4, 0.01 * distance);
  return cam;
}

absl::Status RenderTurntable(const TurntableScene& scene, const TurntableOptions& options,
                             const std::function<absl::Status(TurntableSample&&)>& sink,
                             const CancelToken* cancel, const ProgressFn& progress) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(scene.mesh.Validate());
  if (scene.mesh.num_triangles() == 0) {
    return absl::InvalidArgumentError("turntable mesh has no triangles");
  }
  if (scene.mesh.uvs.cols() == 0) {
    return absl::InvalidArgumentError("turntable mesh needs UVs for the UV image U(I)");
  }
  RenderOptions ro = options.render;
  ro.output_color = ro.output_segmentation = ro.output_uv = true;
  const std::vector<TurntableView> views = TurntableGrid(options);
  Renderer renderer;
  RenderOutputs out;
  std::vector<SurfacePoint> points;
  for (size_t i = 0; i < views.size(); ++i) {
    if (cancel != nullptr) RETURN_IF_ERROR(cancel->Check());
    TurntableSample sample;
    sample.index = static_cast<int>(i);
    sample.view = views[i];
    sample.camera = TurntableCamera(scene, options, views[i]);
    points.clear();
    if (scene.landmarks_for_view) {
      auto lms = scene.landmarks_for_view(sample.camera);
      if (!lms.ok()) {
        return Annotate(lms.status(), absl::StrCat("landmarks for turntable view ", i));
      }
      points = *std::move(lms);
    }
    sample.landmarks_head.resize(points.size());
    for (size_t k = 0; k < points.size(); ++k) {
      const SurfacePoint& p = points[k];
      if (p.triangle < 0) {
        sample.landmarks_head[k] = p.position;
        continue;
      }
      if (p.triangle >= scene.mesh.num_triangles()) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "landmark %d of view %d is on triangle %d, the mesh has %d", k, i, p.triangle,
            scene.mesh.num_triangles()));
      }
      sample.landmarks_head[k].setZero();
      for (int c = 0; c < 3; ++c) {
        sample.landmarks_head[k] +=
            p.barycentric[c] * scene.mesh.positions.col(scene.mesh.triangles(c, p.triangle));
      }
    }
    RETURN_IF_ERROR(Annotate(renderer.Render(scene.mesh, sample.camera, scene.texture,
                                             scene.region_colors.empty() ? nullptr
                                                                         : &scene.region_colors,
                                             ro, points, &out),
                             absl::StrCat("turntable view ", i)));
    sample.color = std::move(out.color);
    sample.segmentation = std::move(out.segmentation);
    sample.labels = std::move(out.labels);
    sample.uv = std::move(out.uv);
    sample.uv_mask = std::move(out.uv_mask);
    sample.landmarks = out.landmarks;
    RETURN_IF_ERROR(sink(std::move(sample)));
    if (progress) {
      progress(static_cast<double>(i + 1) / views.size(),
               absl::StrFormat("rendered turntable view %d of %d", i + 1, views.size()));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<TurntableSample>> RenderTurntableSamples(
    const TurntableScene& scene, const TurntableOptions& options, const CancelToken* cancel,
    const ProgressFn& progress) {
  std::vector<TurntableSample> samples;
  RETURN_IF_ERROR(RenderTurntable(
      scene, options,
      [&](TurntableSample&& s) {
        samples.push_back(std::move(s));
        return absl::OkStatus();
      },
      cancel, progress));
  return samples;
}

absl::StatusOr<TurntableScene> HeadTurntableScene(const head::HeadMesh& head,
                                                  const Eigen::Matrix3Xf* positions,
                                                  const Texture* texture) {
  const Eigen::Matrix3Xf& pos = positions != nullptr ? *positions : head.positions;
  if (pos.cols() != head.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "positions have %d vertices, the head mesh has %d", pos.cols(), head.num_vertices()));
  }
  if (head.triangle_region.size() != static_cast<size_t>(head.num_triangles())) {
    return absl::InvalidArgumentError("head mesh has no per-triangle regions");
  }
  TurntableScene scene;
  scene.mesh.positions = pos;
  scene.mesh.uvs = head.uvs;
  scene.mesh.triangles = head.triangles;
  scene.mesh.triangle_region.resize(head.triangle_region.size());
  for (size_t t = 0; t < head.triangle_region.size(); ++t) {
    scene.mesh.triangle_region[t] = static_cast<uint8_t>(head.triangle_region[t]);
  }
  for (int r = 0; r < head::kNumRegions; ++r) {
    const auto rgb = head::RegionColor(static_cast<head::Region>(r));
    scene.region_colors.emplace_back(rgb[0] / 255.f, rgb[1] / 255.f, rgb[2] / 255.f);
    scene.region_names.emplace_back(head::RegionName(static_cast<head::Region>(r)));
  }
  // Normals once per scene, averaged over welded duplicates so UV seams do not show.
  Eigen::Matrix3Xf normals = ComputeVertexNormals(pos, head.triangles);
  if (head.weld.size() == static_cast<size_t>(head.num_vertices())) {
    Eigen::Matrix3Xf sum = Eigen::Matrix3Xf::Zero(3, normals.cols());
    for (int v = 0; v < head.num_vertices(); ++v) sum.col(head.weld[v]) += normals.col(v);
    for (int v = 0; v < head.num_vertices(); ++v) {
      normals.col(v) = sum.col(head.weld[v]).normalized();
    }
  }
  scene.mesh.normals = std::move(normals);
  scene.texture = texture;
  // Frame the bounding box centre; the sphere around it sets the distance.
  const Eigen::Vector3f lo = pos.rowwise().minCoeff(), hi = pos.rowwise().maxCoeff();
  scene.look_at_head = (0.5f * (lo + hi)).cast<double>();
  // Each landmark becomes a point on one triangle: the one holding all its vertices.
  std::vector<std::vector<int>> vertex_triangles(head.num_vertices());
  for (int t = 0; t < head.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) vertex_triangles[head.triangles(k, t)].push_back(t);
  }
  auto to_render_point = [tris = head.triangles, vertex_triangles,
                          posed = pos](const head::SurfacePoint& hp) -> SurfacePoint {
    SurfacePoint sp;
    for (int t : vertex_triangles[hp.vertex[0]]) {
      Eigen::Vector3f bary = Eigen::Vector3f::Zero();
      bool all_found = true;
      for (int k = 0; k < 3 && all_found; ++k) {
        if (hp.weight[k] == 0) continue;
        int c = 0;
        while (c < 3 && tris(c, t) != hp.vertex[k]) ++c;
        if (c == 3) {
          all_found = false;
        } else {
          bary[c] += hp.weight[k];
        }
      }
      if (all_found) {
        sp.triangle = t;
        sp.barycentric = bary;
        return sp;
      }
    }
    // Not on one triangle (not expected for edge/vertex points): keep the 3D point.
    for (int k = 0; k < 3; ++k) sp.position += hp.weight[k] * posed.col(hp.vertex[k]);
    return sp;
  };
  ASSIGN_OR_RETURN(head::JawContourRows rows, head::BuildJawContourRows(head));
  const auto& frontal = head::FrontalLandmarks68();
  std::vector<SurfacePoint> fixed_points(head::kNumLandmarks68);
  for (int k = 17; k < head::kNumLandmarks68; ++k) fixed_points[k] = to_render_point(frontal[k]);
  auto rows_ptr = std::make_shared<const head::JawContourRows>(std::move(rows));
  auto posed = std::make_shared<const Eigen::Matrix3Xf>(pos);
  scene.landmarks_for_view = [rows_ptr, posed, fixed_points, to_render_point](
                                 const Camera& cam) -> absl::StatusOr<std::vector<SurfacePoint>> {
    // The jaw line slides with the silhouette of this very (perspective) view.
    const head::ProjectFn project = [&cam](const Eigen::Vector3d& p_head) {
      return cam.ProjectCam(cam.cam_from_world * p_head);
    };
    const std::array<head::SurfacePoint, 17> jaw =
        head::PickJawContour(*rows_ptr, *posed, project);
    std::vector<SurfacePoint> points = fixed_points;
    for (int k = 0; k < 17; ++k) points[k] = to_render_point(jaw[k]);
    return points;
  };
  return scene;
}

}  // namespace avatar::render

#include "common/motion/random_rig_set.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <random>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/match.h"
#include "common/render/turntable.h"
#include "common/util/status_macros.h"

namespace avatar::motion {
namespace {

// Shapes of each group, in ARKit order.
const std::array<std::vector<int>, kNumShapeGroups>& GroupShapes() {
  static const auto* groups = [] {
    auto* g = new std::array<std::vector<int>, kNumShapeGroups>();
    for (int s = 0; s < rig::kNumArkitShapes; ++s) {
      (*g)[static_cast<int>(ShapeGroupOf(s))].push_back(s);
    }
    return g;
  }();
  return *groups;
}

// Zero-mean Gaussian truncated to [-max, max] by rejection (max >= sigma / 4 keeps the
// acceptance rate above 20 %; Validate enforces max > 0 when sigma > 0).
double TruncatedGaussian(double sigma, double max, std::mt19937_64& rng) {
  if (sigma <= 0) return 0;
  std::normal_distribution<double> normal(0.0, sigma);
  for (;;) {
    const double x = normal(rng);
    if (std::abs(x) <= max) return x;
  }
}

absl::Status CheckAngle(const char* name, double sigma, double max, double limit) {
  if (!std::isfinite(sigma) || !std::isfinite(max) || sigma < 0 || max < 0 || max > limit ||
      (sigma > 0 && max <= 0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "random rig set %s: sigma %g and max %g deg must be >= 0, max <= %g, and max > 0 when "
        "sigma > 0",
        name, sigma, max, limit));
  }
  return absl::OkStatus();
}

}  // namespace

ShapeGroup ShapeGroupOf(int shape) {
  const absl::string_view name = rig::ArkitShapeNames()[shape];
  if (absl::StartsWith(name, "eye")) {
    return absl::EndsWith(name, "Left") ? ShapeGroup::kEyeLeft : ShapeGroup::kEyeRight;
  }
  if (absl::StartsWith(name, "brow")) return ShapeGroup::kBrows;
  if (absl::StartsWith(name, "jaw")) return ShapeGroup::kJaw;
  if (absl::StartsWith(name, "mouth")) return ShapeGroup::kMouth;
  if (absl::StartsWith(name, "tongue")) return ShapeGroup::kTongue;
  return ShapeGroup::kCheekNose;  // cheekPuff, cheekSquint*, noseSneer*
}

const char* ShapeGroupName(ShapeGroup group) {
  static constexpr const char* kNames[kNumShapeGroups] = {
      "eye_left", "eye_right", "brows", "jaw", "mouth", "cheek_nose", "tongue"};
  return kNames[static_cast<int>(group)];
}

absl::Status RandomRigSetOptions::Validate() const {
  if (count < 1 || count > 1000000) {
    return absl::InvalidArgumentError(
        absl::StrFormat("random rig set count must be in 1..1000000, got %d", count));
  }
  RETURN_IF_ERROR(CheckAngle("pitch", pitch_sigma_deg, pitch_max_deg, 89));
  RETURN_IF_ERROR(CheckAngle("yaw", yaw_sigma_deg, yaw_max_deg, 180));
  RETURN_IF_ERROR(CheckAngle("roll", roll_sigma_deg, roll_max_deg, 180));
  for (int g = 0; g < kNumShapeGroups; ++g) {
    const int size = static_cast<int>(GroupShapes()[g].size());
    if (max_active[g] < 0 || max_active[g] > size) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "random rig set max_active for group %s must be in 0..%d, got %d",
          ShapeGroupName(static_cast<ShapeGroup>(g)), size, max_active[g]));
    }
  }
  if (resolution < 8 || resolution > 4096) {
    return absl::InvalidArgumentError(
        absl::StrFormat("random rig set resolution must be in 8..4096, got %d", resolution));
  }
  if (!(fov_x_deg > 1 && fov_x_deg < 120)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("random rig set fov_x_deg must be in (1, 120), got %g", fov_x_deg));
  }
  if (!(fill > 0 && fill <= 2)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("random rig set fill must be in (0, 2], got %g", fill));
  }
  return render.Validate();
}

absl::StatusOr<std::vector<RigSample>> SampleRigParameters(const RandomRigSetOptions& o) {
  RETURN_IF_ERROR(o.Validate());
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<float> unit(0.f, 1.f);
  std::vector<RigSample> samples(o.count);
  std::vector<int> pool;
  for (int i = 0; i < o.count; ++i) {
    RigSample& s = samples[i];
    s.index = i;
    s.pitch_deg = TruncatedGaussian(o.pitch_sigma_deg, o.pitch_max_deg, rng);
    s.yaw_deg = TruncatedGaussian(o.yaw_sigma_deg, o.yaw_max_deg, rng);
    s.roll_deg = TruncatedGaussian(o.roll_sigma_deg, o.roll_max_deg, rng);
    s.weights = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
    for (int g = 0; g < kNumShapeGroups; ++g) {
      pool = GroupShapes()[g];
      const int k = std::uniform_int_distribution<int>(0, o.max_active[g])(rng);
      // Partial Fisher-Yates: the first k of the pool become the active shapes.
      for (int j = 0; j < k; ++j) {
        const int pick = std::uniform_int_distribution<int>(j, pool.size() - 1)(rng);
        std::swap(pool[j], pool[pick]);
        s.weights[pool[j]] = unit(rng);
      }
    }
  }
  return samples;
}

PosedHeadRenderer::PosedHeadRenderer(const head::HeadMesh& head, const rig::Rig& rig)
    : head_(head), rig_(rig), renderer_(std::make_unique<render::Renderer>()) {}
PosedHeadRenderer::~PosedHeadRenderer() = default;

absl::StatusOr<std::unique_ptr<PosedHeadRenderer>> PosedHeadRenderer::Create(
    const head::HeadMesh& head, const rig::Rig& rig, int resolution, double fov_x_deg,
    double fill) {
  if (rig.num_vertices() != head.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "rig has %d vertices, the head mesh %d", rig.num_vertices(), head.num_vertices()));
  }
  // Framing from the neutral head, fixed for every sample so only the pose moves the head.
  ASSIGN_OR_RETURN(render::TurntableScene neutral, render::HeadTurntableScene(head, &rig.neutral));
  render::TurntableOptions framing;
  framing.resolution = resolution;
  framing.fov_x_deg = fov_x_deg;
  framing.fill = fill;
  RETURN_IF_ERROR(framing.Validate());
  std::unique_ptr<PosedHeadRenderer> r(new PosedHeadRenderer(head, rig));
  r->rest_camera_ = render::TurntableCamera(neutral, framing, render::TurntableView{});
  return r;
}

absl::Status PosedHeadRenderer::Render(const RigSample& params,
                                       const render::RenderOptions& options, SegSample* out,
                                       render::ImageF* color) {
  RETURN_IF_ERROR(rig::CheckWeights(params.weights));
  if (!std::isfinite(params.pitch_deg) || !std::isfinite(params.yaw_deg) ||
      !std::isfinite(params.roll_deg)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "sample %d: head pose is not finite (pitch %g, yaw %g, roll %g deg)", params.index,
        params.pitch_deg, params.yaw_deg, params.roll_deg));
  }
  RETURN_IF_ERROR(rig::EvaluateRig(rig_, params.weights, &positions_));
  // The scene of this expression: its normals, and landmarks whose jaw line follows this
  // very silhouette.
  ASSIGN_OR_RETURN(render::TurntableScene scene, render::HeadTurntableScene(head_, &positions_));
  const Eigen::Isometry3d world_from_head =
      rig::HeadPoseFromEuler(static_cast<float>(params.pitch_deg),
                             static_cast<float>(params.yaw_deg),
                             static_cast<float>(params.roll_deg))
          .cast<double>();
  out->params = params;
  out->camera = rest_camera_;
  out->camera.cam_from_world = rest_camera_.cam_from_world * world_from_head;
  ASSIGN_OR_RETURN(std::vector<render::SurfacePoint> points,
                   scene.landmarks_for_view(out->camera));
  out->landmarks_head.resize(points.size());
  for (size_t k = 0; k < points.size(); ++k) {
    const render::SurfacePoint& p = points[k];
    if (p.triangle < 0) {
      out->landmarks_head[k] = p.position;
      continue;
    }
    out->landmarks_head[k].setZero();
    for (int c = 0; c < 3; ++c) {
      out->landmarks_head[k] +=
          p.barycentric[c] * positions_.col(scene.mesh.triangles(c, p.triangle));
    }
  }
  render::RenderOptions ro = options;
  ro.output_segmentation = true;
  ro.output_color = color != nullptr;
  ro.output_uv = ro.output_normals = ro.output_triangle_ids = false;
  render::RenderOutputs outputs;
  RETURN_IF_ERROR(Annotate(renderer_->Render(scene.mesh, out->camera, nullptr,
                                             &scene.region_colors, ro, points, &outputs),
                           absl::StrCat("rendering rig sample ", params.index)));
  out->segmentation = std::move(outputs.segmentation);
  out->labels = std::move(outputs.labels);
  out->landmarks = std::move(outputs.landmarks);
  if (color != nullptr) *color = std::move(outputs.color);
  return absl::OkStatus();
}

absl::Status RenderRandomRigSet(const head::HeadMesh& head, const rig::Rig& rig,
                                const RandomRigSetOptions& options,
                                const std::function<absl::Status(SegSample&&)>& sink,
                                const CancelToken* cancel, const ProgressFn& progress) {
  ASSIGN_OR_RETURN(std::vector<RigSample> params, SampleRigParameters(options));
  ASSIGN_OR_RETURN(std::unique_ptr<PosedHeadRenderer> renderer,
                   PosedHeadRenderer::Create(head, rig, options.resolution, options.fov_x_deg,
                                             options.fill));
  for (size_t i = 0; i < params.size(); ++i) {
    if (cancel != nullptr) RETURN_IF_ERROR(cancel->Check());
    SegSample sample;
    RETURN_IF_ERROR(renderer->Render(params[i], options.render, &sample));
    RETURN_IF_ERROR(sink(std::move(sample)));
    if (progress) {
      progress(static_cast<double>(i + 1) / params.size(),
               absl::StrFormat("rendered random rig sample %d of %d", i + 1, params.size()));
    }
  }
  return absl::OkStatus();
}

}  // namespace avatar::motion

#include "common/diffrender/seg_objective.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace avatar::diffrender {
namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

Eigen::Matrix3d Rot(const Eigen::Vector3d& axis, double angle) {
  return Eigen::AngleAxisd(angle, axis).toRotationMatrix();
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& a) {
  Eigen::Matrix3d m;
  m << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
  return m;
}

// Jaw rotation R = Rz(e.z) Ry(e.y) Rx(e.x) (rig.cc's EulerXyz) and its partials.
void JawRotation(const Eigen::Vector3d& e, Eigen::Matrix3d* r, Eigen::Matrix3d dr[3]) {
  const Eigen::Matrix3d rx = Rot(Eigen::Vector3d::UnitX(), e.x());
  const Eigen::Matrix3d ry = Rot(Eigen::Vector3d::UnitY(), e.y());
  const Eigen::Matrix3d rz = Rot(Eigen::Vector3d::UnitZ(), e.z());
  *r = rz * ry * rx;
  if (dr != nullptr) {
    dr[0] = rz * ry * rx * Skew(Eigen::Vector3d::UnitX());
    dr[1] = rz * ry * Skew(Eigen::Vector3d::UnitY()) * rx;
    dr[2] = Skew(Eigen::Vector3d::UnitZ()) * rz * ry * rx;
  }
}

}  // namespace

PoseParams PoseFromDegrees(double pitch_deg, double yaw_deg, double roll_deg,
                           const Eigen::Vector3d& translation_m) {
  PoseParams p;
  p << pitch_deg * kDegToRad, yaw_deg * kDegToRad, roll_deg * kDegToRad, translation_m;
  return p;
}

Eigen::Isometry3d WorldFromHead(const PoseParams& pose) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Rot(Eigen::Vector3d::UnitY(), pose[1]) * Rot(Eigen::Vector3d::UnitX(), pose[0]) *
               Rot(Eigen::Vector3d::UnitZ(), pose[2]);
  t.translation() = pose.tail<3>();
  return t;
}

Eigen::Matrix3Xf SegTriangleColors(const head::HeadMesh& mesh) {
  Eigen::Matrix3Xf colors(3, mesh.num_triangles());
  for (int f = 0; f < mesh.num_triangles(); ++f) {
    const std::array<uint8_t, 3> c = head::RegionColor(mesh.triangle_region[f]);
    colors.col(f) << c[0] / 255.f, c[1] / 255.f, c[2] / 255.f;
  }
  return colors;
}

absl::StatusOr<render::ImageF> ImageFromBgr(const cv::Mat& bgr) {
  if (bgr.empty()) return absl::InvalidArgumentError("target image is empty");
  if (bgr.type() != CV_8UC3 && bgr.type() != CV_32FC3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "target image must be 8-bit or float BGR (CV_8UC3 / CV_32FC3), got type ", bgr.type()));
  }
  render::ImageF out(bgr.cols, bgr.rows, 3);
  for (int y = 0; y < bgr.rows; ++y) {
    for (int x = 0; x < bgr.cols; ++x) {
      float* o = out.at(x, y);
      if (bgr.type() == CV_8UC3) {
        const cv::Vec3b& p = bgr.at<cv::Vec3b>(y, x);
        for (int c = 0; c < 3; ++c) o[c] = p[2 - c] / 255.f;
      } else {
        const cv::Vec3f& p = bgr.at<cv::Vec3f>(y, x);
        for (int c = 0; c < 3; ++c) o[c] = p[2 - c];
        if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
          return absl::InvalidArgumentError(
              absl::StrCat("target image has a non-finite value at pixel (", x, ", ", y, ")"));
        }
      }
    }
  }
  return out;
}

absl::StatusOr<std::unique_ptr<SegObjective>> SegObjective::Create(
    const rig::Rig& rig, const head::HeadMesh& mesh, const render::Camera& camera,
    const SoftRasterOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  if (auto s = camera.Validate(); !s.ok()) return s;
  if (rig.num_vertices() != mesh.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrCat("rig has ", rig.num_vertices(),
                                                   " vertices but the mesh has ",
                                                   mesh.num_vertices()));
  }
  if (static_cast<int>(mesh.triangle_region.size()) != mesh.num_triangles()) {
    return absl::InvalidArgumentError("mesh.triangle_region must have one entry per triangle");
  }
  std::unique_ptr<SegObjective> obj(new SegObjective());
  obj->rig_ = &rig;
  obj->mesh_ = &mesh;
  obj->camera_ = camera;
  obj->options_ = options;
  obj->colors_ = SegTriangleColors(mesh);
  obj->deltas_ = rig.deltas.cast<double>();
  obj->neutral_ = Eigen::Map<const Eigen::VectorXf>(rig.neutral.data(), rig.neutral.size())
                      .cast<double>();
  return obj;
}

absl::Status SegObjective::SetTarget(const render::ImageF& target, const render::ImageF* mask) {
  if (target.empty()) return absl::InvalidArgumentError("target image is empty");
  if (target.width != camera_.width || target.height != camera_.height ||
      target.channels != 3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "target must be ", camera_.width, "x", camera_.height, "x3 (the camera size), got ",
        target.width, "x", target.height, "x", target.channels));
  }
  for (float v : target.data) {
    if (!std::isfinite(v)) return absl::InvalidArgumentError("target has a non-finite value");
  }
  if (mask != nullptr) {
    if (mask->width != target.width || mask->height != target.height || mask->channels != 1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "mask must be ", target.width, "x", target.height, "x1, got ", mask->width, "x",
          mask->height, "x", mask->channels));
    }
    double sum = 0;
    for (float v : mask->data) {
      if (!std::isfinite(v) || v < 0) {
        return absl::InvalidArgumentError("mask values must be finite and non-negative");
      }
      sum += v;
    }
    if (sum <= 0) return absl::InvalidArgumentError("mask is all zero");
    mask_ = *mask;
    mask_sum_ = sum;
  } else {
    mask_.Reset(target.width, target.height, 1, 1.f);
    mask_sum_ = static_cast<double>(target.width) * target.height;
  }
  target_ = target;
  return absl::OkStatus();
}

absl::Status LandmarkAnchor::Validate(int num_vertices) const {
  if (!(weight >= 0) || !std::isfinite(weight)) {
    return absl::InvalidArgumentError("LandmarkAnchor.weight must be finite and >= 0");
  }
  if (!(scale_px > 0) || !std::isfinite(scale_px)) {
    return absl::InvalidArgumentError("LandmarkAnchor.scale_px must be finite and > 0");
  }
  if (prior.size() != 0 && prior.size() != rig::kNumArkitShapes) {
    return absl::InvalidArgumentError(absl::StrCat("LandmarkAnchor.prior needs ",
                                                   rig::kNumArkitShapes, " entries or none (got ",
                                                   prior.size(), ")"));
  }
  if (!prior.allFinite() || (prior.array() < 0).any()) {
    return absl::InvalidArgumentError("LandmarkAnchor.prior must be finite and >= 0");
  }
  if (!(l1_prior >= 0) || !std::isfinite(l1_prior)) {
    return absl::InvalidArgumentError("LandmarkAnchor.l1_prior must be finite and >= 0");
  }
  const size_t k = markers.size();
  if (target_px.size() != k || (!offset_constant.empty() && offset_constant.size() != k) ||
      (!offset_per_jaw_open.empty() && offset_per_jaw_open.size() != k) ||
      (!marker_weight.empty() && marker_weight.size() != k)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "LandmarkAnchor: ", k, " markers need as many targets (got ", target_px.size(),
        ") and, when given, offsets (got ", offset_constant.size(), " and ",
        offset_per_jaw_open.size(), ") and marker weights (got ", marker_weight.size(), ")"));
  }
  for (size_t i = 0; i < marker_weight.size(); ++i) {
    if (!(marker_weight[i] >= 0) || !std::isfinite(marker_weight[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("LandmarkAnchor: marker_weight[", i, "] must be finite and >= 0"));
    }
  }
  for (size_t i = 0; i < k; ++i) {
    for (int j = 0; j < 3; ++j) {
      const int v = markers[i].vertex[j];
      if (v < 0 || v >= num_vertices || !std::isfinite(markers[i].weight[j])) {
        return absl::InvalidArgumentError(absl::StrCat(
            "LandmarkAnchor: marker ", i, " has vertex ", v, " (mesh has ", num_vertices,
            ") or a non-finite weight"));
      }
    }
    if (!target_px[i].allFinite() ||
        (!offset_constant.empty() && !offset_constant[i].allFinite()) ||
        (!offset_per_jaw_open.empty() && !offset_per_jaw_open[i].allFinite())) {
      return absl::InvalidArgumentError(
          absl::StrCat("LandmarkAnchor: marker ", i, " has a non-finite target or offset"));
    }
  }
  return absl::OkStatus();
}

absl::Status SegObjective::SetLandmarkAnchor(const LandmarkAnchor& anchor) {
  if (auto s = anchor.Validate(rig_->num_vertices()); !s.ok()) return s;
  anchor_ = anchor;
  return absl::OkStatus();
}

absl::Status SegObjective::EvaluateShape(const Eigen::VectorXf& weights,
                                         Eigen::Matrix3Xd* shape_head) {
  if (auto s = rig::CheckWeights(weights); !s.ok()) return s;
  const Eigen::VectorXd w = weights.cast<double>().cwiseMax(0.0).cwiseMin(1.0);
  pre_skin_.noalias() = deltas_ * w;
  pre_skin_ += neutral_;
  Eigen::Vector3d euler = Eigen::Vector3d::Zero(), trans = Eigen::Vector3d::Zero();
  for (int i = 0; i < rig::kNumArkitShapes; ++i) {
    euler += w[i] * rig_->jaw_euler_rad[i].cast<double>();
    trans += w[i] * rig_->jaw_translation_m[i].cast<double>();
  }
  Eigen::Matrix3d r;
  JawRotation(euler, &r, nullptr);
  const Eigen::Matrix3d a = r - Eigen::Matrix3d::Identity();
  const Eigen::Vector3d c = rig_->jaw_pivot_head.cast<double>();
  *shape_head = Eigen::Map<const Eigen::Matrix3Xd>(pre_skin_.data(), 3, rig_->num_vertices());
  for (int v : rig_->jaw_vertices) {
    const Eigen::Vector3d p = shape_head->col(v);
    shape_head->col(v) += rig_->jaw_weight[v] * (a * (p - c) + trans);
  }
  return absl::OkStatus();
}

absl::Status SegObjective::Evaluate(const PoseParams& pose, const Eigen::VectorXf& weights,
                                    bool with_gradient, SegEvaluation* out) {
  if (target_.empty()) return absl::FailedPreconditionError("SegObjective: call SetTarget first");
  if (!pose.allFinite()) return absl::InvalidArgumentError("pose contains NaN or infinity");
  if (auto s = EvaluateShape(weights, &shape_); !s.ok()) return s;
  const Eigen::Isometry3d world_from_head = WorldFromHead(pose);
  const Eigen::Isometry3d cam_from_head = camera_.cam_from_world * world_from_head;
  cam_points_ = (cam_from_head.linear() * shape_).colwise() + cam_from_head.translation();
  if (auto s = raster_.Forward(cam_points_, mesh_->triangles, colors_, camera_, options_,
                               &out->image);
      !s.ok()) {
    return s;
  }
  // Loss and dL/dImage = 2 m (F - T) / sum(m).
  const int npix = camera_.width * camera_.height;
  d_image_.Reset(camera_.width, camera_.height, 3);
  double loss = 0;
  const double inv_n = 1.0 / mask_sum_;
  for (int i = 0; i < npix; ++i) {
    const double m = mask_.data[i];
    for (int c = 0; c < 3; ++c) {
      const double d = out->image.data[3 * i + c] - target_.data[3 * i + c];
      loss += m * d * d;
      d_image_.data[3 * i + c] = static_cast<float>(2 * m * d * inv_n);
    }
  }
  out->loss = loss * inv_n;
  out->landmark_loss = 0;
  out->grad_pose.setZero();
  out->grad_weights.setZero(rig::kNumArkitShapes);

  // Landmark term: marker k at X_head = sum_j b_j S_(v_j) + c_k + jawOpen j_k, projected.
  const int num_markers = anchor_.weight > 0 ? static_cast<int>(anchor_.markers.size()) : 0;
  const double jaw_open = std::clamp(static_cast<double>(weights[rig::kJawOpen]), 0.0, 1.0);
  marker_head_.resize(3, num_markers);
  marker_grad_cam_.setZero(3, num_markers);  // dL/dX_cam per marker
  if (num_markers > 0) {
    const double c = anchor_.weight / (num_markers * anchor_.scale_px * anchor_.scale_px);
    double lm_loss = 0;
    for (int k = 0; k < num_markers; ++k) {
      const head::SurfacePoint& sp = anchor_.markers[k];
      Eigen::Vector3d x = Eigen::Vector3d::Zero();
      for (int j = 0; j < 3; ++j) x += static_cast<double>(sp.weight[j]) * shape_.col(sp.vertex[j]);
      if (!anchor_.offset_constant.empty()) x += anchor_.offset_constant[k];
      if (!anchor_.offset_per_jaw_open.empty()) x += jaw_open * anchor_.offset_per_jaw_open[k];
      marker_head_.col(k) = x;
      const Eigen::Vector3d p = cam_from_head * x;
      if (p.z() <= 1e-9) continue;  // behind the camera: no pull (the image term governs)
      const double wk = anchor_.marker_weight.empty() ? 1.0 : anchor_.marker_weight[k];
      const double ck = c * wk * wk;
      const Eigen::Vector2d r = camera_.ProjectCam(p) - anchor_.target_px[k];
      lm_loss += ck * r.squaredNorm();
      const double iz = 1.0 / p.z();
      marker_grad_cam_.col(k) << 2 * ck * camera_.fx * iz * r.x(),
          2 * ck * camera_.fy * iz * r.y(),
          -2 * ck * iz * iz * (camera_.fx * p.x() * r.x() + camera_.fy * p.y() * r.y());
    }
    if (HasWeightPrior()) {
      const double c_prior = anchor_.weight / num_markers;
      for (int i = 0; i < rig::kNumArkitShapes; ++i) {
        const double w = std::clamp(static_cast<double>(weights[i]), 0.0, 1.0);
        const double p = anchor_.prior.size() != 0 ? anchor_.prior[i] : 0.0;
        lm_loss += c_prior * (p * w * w + 2 * anchor_.l1_prior * w);
      }
    }
    out->landmark_loss = lm_loss;
    out->loss += lm_loss;
  }
  if (!with_gradient) return absl::OkStatus();
  if (auto s = raster_.Backward(d_image_, &d_cam_); !s.ok()) return s;

  // Pose: world = R S + t, cam = Rc world + tc.
  const Eigen::Matrix3d rc = camera_.cam_from_world.linear();
  const Eigen::Matrix3Xd g_world = rc.transpose() * d_cam_;
  const Eigen::Matrix3Xd g_marker_world = rc.transpose() * marker_grad_cam_;
  out->grad_pose.tail<3>() = g_world.rowwise().sum() + g_marker_world.rowwise().sum();
  // dL/dR (as a 3 x 3 matrix).
  const Eigen::Matrix3d m =
      g_world * shape_.transpose() + g_marker_world * marker_head_.transpose();
  const Eigen::Matrix3d ry = Rot(Eigen::Vector3d::UnitY(), pose[1]);
  const Eigen::Matrix3d rx = Rot(Eigen::Vector3d::UnitX(), pose[0]);
  const Eigen::Matrix3d rz = Rot(Eigen::Vector3d::UnitZ(), pose[2]);
  const Eigen::Matrix3d d_pitch = ry * rx * Skew(Eigen::Vector3d::UnitX()) * rz;
  const Eigen::Matrix3d d_yaw = Skew(Eigen::Vector3d::UnitY()) * ry * rx * rz;
  const Eigen::Matrix3d d_roll = ry * rx * rz * Skew(Eigen::Vector3d::UnitZ());
  out->grad_pose[0] = m.cwiseProduct(d_pitch).sum();
  out->grad_pose[1] = m.cwiseProduct(d_yaw).sum();
  out->grad_pose[2] = m.cwiseProduct(d_roll).sum();

  // Weights: the markers' gradients go to their vertices, and the offsets' jawOpen term.
  Eigen::Matrix3Xd g_shape = world_from_head.linear().transpose() * g_world;
  const Eigen::Matrix3Xd g_marker_head = world_from_head.linear().transpose() * g_marker_world;
  double g_jaw_open = 0;
  for (int k = 0; k < num_markers; ++k) {
    const head::SurfacePoint& sp = anchor_.markers[k];
    for (int j = 0; j < 3; ++j) {
      g_shape.col(sp.vertex[j]) += static_cast<double>(sp.weight[j]) * g_marker_head.col(k);
    }
    if (!anchor_.offset_per_jaw_open.empty()) {  // one-sided at the clamp, as the rig's
      g_jaw_open += g_marker_head.col(k).dot(anchor_.offset_per_jaw_open[k]);
    }
  }
  if (auto s = WeightGradient(weights, g_shape, &out->grad_weights); !s.ok()) return s;
  out->grad_weights[rig::kJawOpen] += g_jaw_open;
  if (num_markers > 0 && HasWeightPrior()) {
    const double c_prior = anchor_.weight / num_markers;
    for (int i = 0; i < rig::kNumArkitShapes; ++i) {
      const double w = std::clamp(static_cast<double>(weights[i]), 0.0, 1.0);
      const double p = anchor_.prior.size() != 0 ? anchor_.prior[i] : 0.0;
      out->grad_weights[i] += c_prior * (2 * p * w + 2 * anchor_.l1_prior);
    }
  }
  return absl::OkStatus();
}

absl::Status SegObjective::WeightGradient(const Eigen::VectorXf& weights,
                                          const Eigen::Matrix3Xd& g_shape,
                                          Eigen::VectorXd* grad_weights) {
  if (g_shape.cols() != rig_->num_vertices()) {
    return absl::InvalidArgumentError("WeightGradient: g_shape must have one column per vertex");
  }
  if (auto s = EvaluateShape(weights, &shape_); !s.ok()) return s;
  // Weights: S_v = p_v + M_v (A (p_v - c) + T) with p = N + D w, A = R(e(w)) - I.
  const Eigen::VectorXd w = weights.cast<double>().cwiseMax(0.0).cwiseMin(1.0);
  Eigen::Vector3d euler = Eigen::Vector3d::Zero();
  for (int i = 0; i < rig::kNumArkitShapes; ++i) {
    euler += w[i] * rig_->jaw_euler_rad[i].cast<double>();
  }
  Eigen::Matrix3d r, dr[3];
  JawRotation(euler, &r, dr);
  const Eigen::Matrix3d a = r - Eigen::Matrix3d::Identity();
  const Eigen::Vector3d c = rig_->jaw_pivot_head.cast<double>();
  // h = (dS/dp)^T g_shape per vertex, for the linear (delta) part.
  Eigen::VectorXd h = Eigen::Map<const Eigen::VectorXd>(g_shape.data(), g_shape.size());
  Eigen::Matrix3d j = Eigen::Matrix3d::Zero();  // sum_v M_v g_v (p_v - c)^T
  Eigen::Vector3d g_t = Eigen::Vector3d::Zero();  // sum_v M_v g_v
  for (int v : rig_->jaw_vertices) {
    const double mv = rig_->jaw_weight[v];
    const Eigen::Vector3d g = g_shape.col(v);
    const Eigen::Vector3d p = pre_skin_.segment<3>(3 * static_cast<size_t>(v));
    h.segment<3>(3 * static_cast<size_t>(v)) += mv * a.transpose() * g;
    j += mv * g * (p - c).transpose();
    g_t += mv * g;
  }
  (*grad_weights) = deltas_.transpose() * h;
  Eigen::Vector3d g_euler;
  for (int k = 0; k < 3; ++k) g_euler[k] = dr[k].cwiseProduct(j).sum();
  for (int i = 0; i < rig::kNumArkitShapes; ++i) {
    (*grad_weights)[i] += g_euler.dot(rig_->jaw_euler_rad[i].cast<double>()) +
                            g_t.dot(rig_->jaw_translation_m[i].cast<double>());
  }
  return absl::OkStatus();
}

}  // namespace avatar::diffrender

#include "common/fit/rigid_fit.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>

#include <Eigen/Cholesky>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"

namespace avatar::fit {
namespace {

constexpr int kNumJaw = 17;

bool IsJaw(int l) { return l < kNumJaw; }

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// Huber cost of a residual of length r, threshold delta (0.5 r² inside).
double Huber(double r, double delta) {
  return r <= delta ? 0.5 * r * r : delta * (r - 0.5 * delta);
}

struct Problem {
  const render::Camera* intrinsics;  // cam_from_world unused
  std::vector<Eigen::Vector3d> points_head;  // markers of the used landmarks
  std::vector<Eigen::Vector2d> observed_px;
  std::vector<double> weight;  // per used landmark (RigidFitOptions::landmark_weight)
  double delta_px;

  Eigen::Vector2d Project(const Eigen::Isometry3d& cam_from_head, int i) const {
    Eigen::Vector3d x = cam_from_head * points_head[i];
    x.z() = std::max(x.z(), 1e-6);
    return intrinsics->ProjectCam(x);
  }
  double Cost(const Eigen::Isometry3d& cam_from_head) const {
    double c = 0;
    for (size_t i = 0; i < points_head.size(); ++i) {
      c += Huber(weight[i] * (observed_px[i] - Project(cam_from_head, static_cast<int>(i))).norm(),
                 delta_px);
    }
    return c;
  }
};

// One frontal-guess pose: the head looking at the camera, scaled so the markers' eye
// distance matches the landmarks', centred on the landmarks' centroid.
Eigen::Isometry3d FrontalGuess(const Problem& p, double iod_model_m, double iod_px) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  const double z = p.intrinsics->fx * iod_model_m / std::max(iod_px, 1e-6);
  Eigen::Vector2d c_px = Eigen::Vector2d::Zero();
  Eigen::Vector3d c_head = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < p.points_head.size(); ++i) {
    c_px += p.observed_px[i];
    c_head += p.points_head[i];
  }
  c_px /= p.points_head.size();
  c_head /= p.points_head.size();
  const Eigen::Vector3d c_cam((c_px.x() - p.intrinsics->cx) * z / p.intrinsics->fx,
                              (c_px.y() - p.intrinsics->cy) * z / p.intrinsics->fy, z);
  pose.translation() = c_cam - pose.linear() * c_head;
  return pose;
}

// SQPnP (globally optimal for the algebraic cost); nullopt when OpenCV fails or puts points
// behind the camera.
std::optional<Eigen::Isometry3d> SolvePnp(const Problem& p) {
  if (p.points_head.size() < 4) return std::nullopt;
  try {
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    for (size_t i = 0; i < p.points_head.size(); ++i) {
      obj.emplace_back(p.points_head[i].x(), p.points_head[i].y(), p.points_head[i].z());
      img.emplace_back(p.observed_px[i].x(), p.observed_px[i].y());
    }
    cv::Mat k = (cv::Mat_<double>(3, 3) << p.intrinsics->fx, 0, p.intrinsics->cx, 0,
                 p.intrinsics->fy, p.intrinsics->cy, 0, 0, 1);
    cv::Mat rvec, tvec;
    if (!cv::solvePnP(obj, img, k, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_SQPNP)) {
      return std::nullopt;
    }
    cv::Mat rmat;
    cv::Rodrigues(rvec, rmat);
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) pose.linear()(r, c) = rmat.at<double>(r, c);
      pose.translation()(r) = tvec.at<double>(r);
    }
    for (const Eigen::Vector3d& x : p.points_head) {
      if ((pose * x).z() <= 0) return std::nullopt;
    }
    if (!pose.matrix().allFinite()) return std::nullopt;
    return pose;
  } catch (const std::exception&) {
    return std::nullopt;  // degenerate configuration: the frontal guess is used instead
  }
}

}  // namespace

std::vector<int> RigidLandmarks() {
  std::vector<int> l;
  for (int i = 17; i <= 47; ++i) l.push_back(i);  // brows, nose, eyes (corners and lids)
  return l;
}
std::vector<int> AllLandmarks() {
  std::vector<int> l(head::kNumLandmarks68);
  for (int i = 0; i < head::kNumLandmarks68; ++i) l[i] = i;
  return l;
}
std::vector<int> AllButInnerLips() {
  std::vector<int> l;
  for (int i = 0; i < 60; ++i) l.push_back(i);
  return l;
}

absl::Status RigidFitOptions::Validate() const {
  if (!(fov_x_deg > 1.0 && fov_x_deg < 170.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("RigidFitOptions.fov_x_deg must be in (1, 170), got ", fov_x_deg));
  }
  if (landmarks.size() < 6) {
    return absl::InvalidArgumentError(absl::StrCat(
        "RigidFitOptions.landmarks needs at least 6 points, got ", landmarks.size()));
  }
  std::array<bool, head::kNumLandmarks68> seen{};
  for (int l : landmarks) {
    if (l < 0 || l >= head::kNumLandmarks68 || seen[l]) {
      return absl::InvalidArgumentError(absl::StrCat(
          "RigidFitOptions.landmarks: index ", l, " is out of 0..67 or repeated"));
    }
    seen[l] = true;
  }
  if (!(huber_iod > 0)) {
    return absl::InvalidArgumentError("RigidFitOptions.huber_iod must be > 0");
  }
  for (const Eigen::Vector3d& o : marker_offsets) {
    // A calibration moves a marker by millimetres; 5 cm is a different point of the face.
    if (!o.allFinite() || o.norm() > 0.05) {
      return absl::InvalidArgumentError(
          "RigidFitOptions.marker_offsets must be finite and at most 5 cm long");
    }
  }
  for (double w : landmark_weight) {
    if (!(w > 0 && w <= 100)) {
      return absl::InvalidArgumentError("RigidFitOptions.landmark_weight must be in (0, 100]");
    }
  }
  if (max_iterations < 1 || jaw_repick_every < 1) {
    return absl::InvalidArgumentError(
        "RigidFitOptions.max_iterations and jaw_repick_every must be >= 1");
  }
  if (!(tolerance >= 0)) return absl::InvalidArgumentError("RigidFitOptions.tolerance < 0");
  return absl::OkStatus();
}

absl::StatusOr<RigidFitContext> RigidFitContext::Create(const head::HeadMesh& mesh) {
  RigidFitContext c;
  ASSIGN_OR_RETURN(c.jaw_rows, head::BuildJawContourRows(mesh));
  return c;
}

absl::Status CheckLandmarks(const Landmarks68& landmarks_px, int width, int height) {
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("image size must be positive, got ", width, "x", height));
  }
  for (int i = 0; i < head::kNumLandmarks68; ++i) {
    if (!landmarks_px[i].allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("landmark ", i, " is not finite (NaN or inf)"));
    }
  }
  if (InterOcularPx(landmarks_px) < 1.0) {
    return absl::InvalidArgumentError(
        "landmarks 36 and 45 (outer eye corners) coincide: not a face");
  }
  return absl::OkStatus();
}

MarkerOffsets68 ZeroMarkerOffsets() {
  MarkerOffsets68 z;
  for (auto& v : z) v.setZero();
  return z;
}

LandmarkWeights68 EqualLandmarkWeights() {
  LandmarkWeights68 w;
  w.fill(1.0);
  return w;
}

double InterOcularPx(const Landmarks68& landmarks_px) {
  return (landmarks_px[36] - landmarks_px[45]).norm();
}

std::array<head::SurfacePoint, head::kNumLandmarks68> PickMarkers(
    const head::JawContourRows& rows, const Eigen::Matrix3Xf& positions,
    const render::Camera& camera) {
  std::array<head::SurfacePoint, head::kNumLandmarks68> m = head::FrontalLandmarks68();
  // PosedMarkers68's convention (the head library's definition of the sliding contour): an
  // orthographic view along the camera's axis. Perspective picks differ by a vertex or so
  // at 0.5 m, below dlib's jaw noise, and keeping one definition keeps fits comparable.
  const Eigen::Matrix3d cam_from_head = camera.cam_from_world.linear();
  const head::ProjectFn project = [&](const Eigen::Vector3d& p) -> Eigen::Vector2d {
    return (cam_from_head * p).head<2>();
  };
  const auto jaw = head::PickJawContour(rows, positions, project);
  for (int k = 0; k < kNumJaw; ++k) m[k] = jaw[k];
  return m;
}

absl::StatusOr<RigidFit> FitRigidPose(const head::HeadMesh& mesh,
                                      const Eigen::Matrix3Xf& positions,
                                      const Landmarks68& landmarks_px, int width, int height,
                                      const RigidFitOptions& options,
                                      const std::optional<Eigen::Isometry3d>& initial) {
  ASSIGN_OR_RETURN(RigidFitContext context, RigidFitContext::Create(mesh));
  return FitRigidPose(context, mesh, positions, landmarks_px, width, height, options, initial);
}

absl::StatusOr<RigidFit> FitRigidPose(const RigidFitContext& context,
                                      const head::HeadMesh& mesh,
                                      const Eigen::Matrix3Xf& positions,
                                      const Landmarks68& landmarks_px, int width, int height,
                                      const RigidFitOptions& options,
                                      const std::optional<Eigen::Isometry3d>& initial) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(CheckLandmarks(landmarks_px, width, height));
  if (positions.cols() != mesh.num_vertices() || positions.cols() == 0) {
    return absl::InvalidArgumentError(absl::StrCat("positions have ", positions.cols(),
                                                   " vertices, mesh has ",
                                                   mesh.num_vertices()));
  }
  if (!positions.allFinite()) {
    return absl::InvalidArgumentError("positions contain non-finite coordinates");
  }
  if (initial && !initial->matrix().allFinite()) {
    return absl::InvalidArgumentError("initial cam_from_head is not finite");
  }

  RigidFit fit;
  fit.camera = render::Camera::FromFov(width, height, options.fov_x_deg,
                                       Eigen::Isometry3d::Identity());
  fit.markers = head::FrontalLandmarks68();
  const double iod_px = InterOcularPx(landmarks_px);
  const bool uses_jaw = std::any_of(options.landmarks.begin(), options.landmarks.end(), IsJaw);

  Problem p;
  p.intrinsics = &fit.camera;
  p.delta_px = options.huber_iod * iod_px;
  const auto load_points = [&]() {
    p.points_head.clear();
    p.observed_px.clear();
    p.weight.clear();
    for (int l : options.landmarks) {
      p.points_head.push_back(head::EvalSurfacePoint(positions, fit.markers[l]) +
                              options.marker_offsets[l]);
      p.observed_px.push_back(landmarks_px[l]);
      p.weight.push_back(options.landmark_weight[l]);
    }
  };
  load_points();

  // Start: the caller's pose, else the better of SQPnP and a frontal guess.
  Eigen::Isometry3d pose;
  if (initial) {
    pose = *initial;
  } else {
    const double iod_m = (head::EvalSurfacePoint(positions, fit.markers[36]) -
                          head::EvalSurfacePoint(positions, fit.markers[45])).norm();
    pose = FrontalGuess(p, iod_m, iod_px);
    if (std::optional<Eigen::Isometry3d> pnp = SolvePnp(p); pnp && p.Cost(*pnp) < p.Cost(pose)) {
      pose = *pnp;
    }
  }

  const int n = static_cast<int>(options.landmarks.size());
  double lambda = 1e-3;
  double cost = std::numeric_limits<double>::infinity();
  for (int it = 0; it < options.max_iterations; ++it) {
    fit.iterations = it + 1;
    if (uses_jaw && it % options.jaw_repick_every == 0) {
      fit.camera.cam_from_world = pose;
      fit.markers = PickMarkers(context.jaw_rows, positions, fit.camera);
      load_points();
      cost = std::numeric_limits<double>::infinity();
    }
    if (!std::isfinite(cost)) cost = p.Cost(pose);
    // Normal equations of the IRLS-weighted Gauss-Newton step (left rotation increment ω,
    // translation increment δt): x_cam' = Exp(ω) R X + t + δt.
    Eigen::Matrix<double, 6, 6> jtj = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> jtr = Eigen::Matrix<double, 6, 1>::Zero();
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d rx = pose.linear() * p.points_head[i];
      Eigen::Vector3d x = rx + pose.translation();
      x.z() = std::max(x.z(), 1e-6);
      const double iz = 1.0 / x.z();
      const Eigen::Vector2d proj = fit.camera.ProjectCam(x);
      const Eigen::Vector2d r = p.observed_px[i] - proj;
      const double rn = p.weight[i] * r.norm();
      const double w = (rn <= p.delta_px ? 1.0 : p.delta_px / rn) * p.weight[i] * p.weight[i];
      Eigen::Matrix<double, 2, 3> dproj;
      dproj << fit.camera.fx * iz, 0, -fit.camera.fx * x.x() * iz * iz, 0, fit.camera.fy * iz,
          -fit.camera.fy * x.y() * iz * iz;
      Eigen::Matrix<double, 2, 6> j;
      j.leftCols<3>() = -dproj * Skew(rx);
      j.rightCols<3>() = dproj;
      jtj.noalias() += w * j.transpose() * j;
      jtr.noalias() += w * j.transpose() * r;
    }
    bool accepted = false;
    for (int attempt = 0; attempt < 8 && !accepted; ++attempt) {
      Eigen::Matrix<double, 6, 6> a = jtj;
      for (int d = 0; d < 6; ++d) a(d, d) += lambda * std::max(jtj(d, d), 1e-9);
      const Eigen::Matrix<double, 6, 1> delta = a.ldlt().solve(jtr);
      if (!delta.allFinite()) break;
      Eigen::Isometry3d trial = pose;
      const Eigen::Vector3d omega = delta.head<3>();
      const double angle = omega.norm();
      if (angle > 1e-15) {
        trial.linear() = Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix() *
                         pose.linear();
      }
      trial.translation() = pose.translation() + delta.tail<3>();
      const double trial_cost = p.Cost(trial);
      if (trial_cost < cost) {
        const double decrease = (cost - trial_cost) / std::max(cost, 1e-300);
        pose = trial;
        cost = trial_cost;
        lambda = std::max(lambda / 3.0, 1e-9);
        accepted = true;
        // Converged, unless a jaw re-pick is due next (it may change the problem).
        const bool repick_next = uses_jaw && (it + 1) % options.jaw_repick_every == 0;
        if (decrease < options.tolerance && !repick_next) it = options.max_iterations;
      } else {
        lambda *= 4.0;
      }
    }
    if (!accepted) break;  // no decrease possible: at a minimum (to numerical precision)
  }

  fit.camera.cam_from_world = pose;
  fit.markers = PickMarkers(context.jaw_rows, positions, fit.camera);
  std::array<bool, head::kNumLandmarks68> used{};
  for (int l : options.landmarks) used[l] = true;
  double sum_sq = 0;
  for (int l = 0; l < head::kNumLandmarks68; ++l) {
    Eigen::Vector3d x =
        pose * (head::EvalSurfacePoint(positions, fit.markers[l]) + options.marker_offsets[l]);
    x.z() = std::max(x.z(), 1e-6);
    fit.residual_px[l] = landmarks_px[l] - fit.camera.ProjectCam(x);
    if (used[l]) sum_sq += fit.residual_px[l].squaredNorm();
  }
  fit.rms_px = std::sqrt(sum_sq / n);
  fit.rms_iod = fit.rms_px / iod_px;
  return fit;
}

}  // namespace avatar::fit

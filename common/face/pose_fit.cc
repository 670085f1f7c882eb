// Similarity alignment and weak-perspective pitch/yaw fit (see pose_fit.h).
#include "common/face/pose_fit.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "Eigen/Dense"
#include "Eigen/Geometry"
#include "absl/strings/str_cat.h"

namespace avatar::face {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

// Residuals of the weak-perspective model: 2 per stable point.
using Params = Eigen::Matrix<double, 6, 1>;  // pitch, yaw, roll (deg), log scale, tx, ty

WeakPerspectivePose ToPose(const Params& p) {
  WeakPerspectivePose pose;
  pose.pitch_deg = p[0];
  pose.yaw_deg = p[1];
  pose.roll_deg = p[2];
  pose.scale = std::exp(p[3]);
  pose.t = {p[4], p[5]};
  return pose;
}

constexpr int kN = static_cast<int>(kStableIndices.size());
using Residual = Eigen::Matrix<double, 2 * kN, 1>;  // fixed size: no allocation per evaluation

Residual Residuals(const Params& p, const std::vector<Eigen::Vector3d>& X, const std::vector<Eigen::Vector2d>& y) {
  const WeakPerspectivePose pose = ToPose(p);
  const Eigen::Matrix<double, 2, 3> P =
      pose.scale * HeadRotation(pose.pitch_deg, pose.yaw_deg, pose.roll_deg).topRows<2>();
  Residual r;
  for (int i = 0; i < kN; ++i) r.segment<2>(2 * i) = P * X[i] + pose.t - y[i];
  return r;
}

// Levenberg-Marquardt from p0; returns the final parameters (cost in *cost).
Params Solve(Params p, const std::vector<Eigen::Vector3d>& X, const std::vector<Eigen::Vector2d>& y,
             int max_iterations, double* cost) {
  Residual r = Residuals(p, X, y);
  double c = r.squaredNorm();
  double lambda = 1e-3;
  constexpr double kStep[6] = {1e-3, 1e-3, 1e-3, 1e-6, 1e-5, 1e-5};
  for (int it = 0; it < max_iterations; ++it) {
    Eigen::Matrix<double, 2 * kN, 6> J;
    for (int k = 0; k < 6; ++k) {
      Params a = p, b = p;
      a[k] += kStep[k];
      b[k] -= kStep[k];
      J.col(k) = (Residuals(a, X, y) - Residuals(b, X, y)) / (2 * kStep[k]);
    }
    const Eigen::Matrix<double, 6, 6> JtJ = J.transpose() * J;
    const Params g = J.transpose() * r;
    bool improved = false;
    for (int tries = 0; tries < 10 && !improved; ++tries) {
      Eigen::Matrix<double, 6, 6> A = JtJ;
      A.diagonal() += lambda * JtJ.diagonal().cwiseMax(1e-9);
      const Params step = A.ldlt().solve(-g);
      Params q = p + step;
      q[0] = std::clamp(q[0], -89.0, 89.0);
      q[1] = std::clamp(q[1], -89.0, 89.0);
      const Residual rq = Residuals(q, X, y);
      const double cq = rq.squaredNorm();
      if (cq < c) {
        improved = true;
        const double rel = (c - cq) / std::max(c, 1e-30);
        p = q;
        r = rq;
        c = cq;
        lambda = std::max(lambda * 0.3, 1e-9);
        if (rel < 1e-12) it = max_iterations;
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved) break;
  }
  *cost = c;
  return p;
}

}  // namespace

absl::StatusOr<Similarity2d> FitSimilarity(const std::vector<Eigen::Vector2d>& src,
                                           const std::vector<Eigen::Vector2d>& dst) {
  if (src.size() != dst.size() || src.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat("similarity fit needs >= 2 matching points, got ",
                                                   src.size(), " and ", dst.size()));
  }
  const int n = static_cast<int>(src.size());
  Eigen::Matrix2Xd a(2, n), b(2, n);
  for (int i = 0; i < n; ++i) {
    if (!src[i].allFinite() || !dst[i].allFinite()) {
      return absl::InvalidArgumentError("similarity fit: non-finite point");
    }
    a.col(i) = src[i];
    b.col(i) = dst[i];
  }
  const Eigen::Vector2d ma = a.rowwise().mean();
  const double var_a = (a.colwise() - ma).squaredNorm() / n;
  if (!(var_a > 1e-18)) {
    return absl::InvalidArgumentError("similarity fit: source points coincide");
  }
  // Eigen::umeyama: SVD of the cross-covariance with the reflection correction.
  const Eigen::Matrix3d T = Eigen::umeyama(a, b, /*with_scaling=*/true);
  return Similarity2d(T.topRows<2>());
}

Eigen::Vector2d Apply(const Similarity2d& t, const Eigen::Vector2d& x) {
  return t.leftCols<2>() * x + t.col(2);
}

Similarity2d Invert(const Similarity2d& t) {
  Similarity2d out;
  const Eigen::Matrix2d inv = t.leftCols<2>().inverse();
  out.leftCols<2>() = inv;
  out.col(2) = -inv * t.col(2);
  return out;
}

Similarity2d Compose(const Similarity2d& a, const Similarity2d& b) {
  Similarity2d out;
  out.leftCols<2>() = a.leftCols<2>() * b.leftCols<2>();
  out.col(2) = a.leftCols<2>() * b.col(2) + a.col(2);
  return out;
}

Eigen::Matrix3d HeadRotation(double pitch_deg, double yaw_deg, double roll_deg) {
  const Eigen::Matrix3d rx(Eigen::AngleAxisd(-pitch_deg * kDegToRad, Eigen::Vector3d::UnitX()));
  const Eigen::Matrix3d ry(Eigen::AngleAxisd(-yaw_deg * kDegToRad, Eigen::Vector3d::UnitY()));
  const Eigen::Matrix3d rz(Eigen::AngleAxisd(roll_deg * kDegToRad, Eigen::Vector3d::UnitZ()));
  return rz * ry * rx;
}

Eigen::Vector2d ProjectWeakPerspective(const WeakPerspectivePose& pose, const Eigen::Vector3d& X) {
  const Eigen::Matrix3d R = HeadRotation(pose.pitch_deg, pose.yaw_deg, pose.roll_deg);
  return pose.scale * (R * X).head<2>() + pose.t;
}

absl::Status PoseFitOptions::Validate() const {
  if (max_iterations < 1) return absl::InvalidArgumentError("PoseFitOptions.max_iterations must be >= 1");
  if (yaw_starts_deg.empty()) return absl::InvalidArgumentError("PoseFitOptions.yaw_starts_deg is empty");
  return absl::OkStatus();
}

absl::StatusOr<PoseFitResult> FitPose(const Landmarks2d& landmarks_image,
                                      const FaceTemplate& face_template,
                                      const PoseFitOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::vector<Eigen::Vector2d> img, tmpl2d;
  std::vector<Eigen::Vector3d> X;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (int i : kStableIndices) centroid += face_template.markers_head[i];
  centroid /= kStableIndices.size();
  for (int i : kStableIndices) {
    img.push_back(landmarks_image[i]);
    tmpl2d.push_back(face_template.markers_head[i].head<2>());
    X.push_back(face_template.markers_head[i] - centroid);  // centred: decouples t
  }
  absl::StatusOr<Similarity2d> template_from_image = FitSimilarity(img, tmpl2d);
  if (!template_from_image.ok()) return template_from_image.status();
  std::vector<Eigen::Vector2d> aligned;
  for (const auto& p : img) aligned.push_back(Apply(*template_from_image, p));

  Eigen::Vector2d mean_aligned = Eigen::Vector2d::Zero();
  for (const auto& p : aligned) mean_aligned += p;
  mean_aligned /= aligned.size();

  double best_cost = std::numeric_limits<double>::infinity();
  Params best = Params::Zero();
  for (double yaw0 : options.yaw_starts_deg) {
    Params p0;
    p0 << 0.0, yaw0, 0.0, 0.0, mean_aligned.x(), mean_aligned.y();
    double cost = 0;
    const Params p = Solve(p0, X, aligned, options.max_iterations, &cost);
    if (cost < best_cost) {
      best_cost = cost;
      best = p;
    }
  }
  PoseFitResult out;
  out.pitch_deg = best[0];
  out.yaw_deg = best[1];
  // The fit's roll is relative to the similarity-aligned frame; add the alignment's own
  // rotation so roll_deg is the in-plane angle in the image.
  const Similarity2d image_from_template = Invert(*template_from_image);
  out.roll_deg = best[2] + std::atan2(image_from_template(1, 0), image_from_template(0, 0)) / kDegToRad;
  if (out.roll_deg > 180) out.roll_deg -= 360;
  if (out.roll_deg < -180) out.roll_deg += 360;
  out.rms_residual = std::sqrt(best_cost / X.size());
  out.template_from_image = *template_from_image;
  return out;
}

}  // namespace avatar::face

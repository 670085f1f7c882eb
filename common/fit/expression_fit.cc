#include "common/fit/expression_fit.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <Eigen/Cholesky>

#include "absl/strings/str_cat.h"
#include "common/rig/arkit.h"
#include "common/util/status_macros.h"

namespace avatar::fit {
namespace {

double Huber(double r, double delta) {
  return r <= delta ? 0.5 * r * r : delta * (r - 0.5 * delta);
}

}  // namespace

absl::Status ExpressionFitOptions::Validate() const {
  RETURN_IF_ERROR(rigid.Validate());
  if (!(prior >= 0) || !std::isfinite(prior)) {
    return absl::InvalidArgumentError("ExpressionFitOptions.prior must be finite and >= 0");
  }
  if (!std::isfinite(jaw_open_prior)) {
    return absl::InvalidArgumentError("ExpressionFitOptions.jaw_open_prior must be finite");
  }
  if (!(l1_prior >= 0) || !std::isfinite(l1_prior)) {
    return absl::InvalidArgumentError("ExpressionFitOptions.l1_prior must be finite and >= 0");
  }
  if (rounds < 1 || gauss_newton_steps < 1) {
    return absl::InvalidArgumentError(
        "ExpressionFitOptions.rounds and gauss_newton_steps must be >= 1");
  }
  if (!(jacobian_step > 0 && jacobian_step < 0.1)) {
    return absl::InvalidArgumentError("ExpressionFitOptions.jacobian_step must be in (0, 0.1)");
  }
  return absl::OkStatus();
}

Eigen::VectorXd ExpressionFitOptions::PriorPerShape() const {
  Eigen::VectorXd p = Eigen::VectorXd::Constant(rig::kNumArkitShapes, prior);
  if (jaw_open_prior >= 0) p[rig::kJawOpen] = jaw_open_prior;
  return p;
}

absl::StatusOr<ExpressionFitter> ExpressionFitter::Create(const head::HeadMesh& mesh,
                                                          const rig::Rig& rig) {
  const int nv = mesh.num_vertices();
  if (rig.num_vertices() != nv || rig.deltas.rows() != 3 * nv ||
      rig.deltas.cols() != rig::kNumArkitShapes || rig.jaw_weight.size() != nv) {
    return absl::InvalidArgumentError(absl::StrCat(
        "rig (", rig.num_vertices(), " vertices) does not match the mesh (", nv, ")"));
  }
  ExpressionFitter f;
  f.mesh_ = &mesh;
  ASSIGN_OR_RETURN(f.context_, RigidFitContext::Create(mesh));
  std::set<int> used;
  for (const head::SurfacePoint& p : head::FrontalLandmarks68()) {
    for (int k = 0; k < 3; ++k) used.insert(p.vertex[k]);
  }
  for (const auto& row : f.context_.jaw_rows.rows) used.insert(row.begin(), row.end());
  f.vertices_.assign(used.begin(), used.end());
  const int ns = static_cast<int>(f.vertices_.size());
  std::vector<int> sub_of(nv, -1);
  for (int s = 0; s < ns; ++s) sub_of[f.vertices_[s]] = s;

  rig::Rig& sub = f.sub_;
  sub.neutral.resize(3, ns);
  sub.jaw_weight.resize(ns);
  for (int s = 0; s < ns; ++s) {
    sub.neutral.col(s) = rig.neutral.col(f.vertices_[s]);
    sub.jaw_weight(s) = rig.jaw_weight(f.vertices_[s]);
    if (sub.jaw_weight(s) > 0.f) sub.jaw_vertices.push_back(s);
  }
  std::vector<Eigen::Triplet<float>> triplets;
  for (int c = 0; c < rig.deltas.outerSize(); ++c) {
    for (Eigen::SparseMatrix<float>::InnerIterator it(rig.deltas, c); it; ++it) {
      const int s = sub_of[it.row() / 3];
      if (s >= 0) triplets.emplace_back(3 * s + it.row() % 3, it.col(), it.value());
    }
  }
  sub.deltas.resize(3 * ns, rig::kNumArkitShapes);
  sub.deltas.setFromTriplets(triplets.begin(), triplets.end());
  sub.jaw_pivot_head = rig.jaw_pivot_head;
  sub.jaw_euler_rad = rig.jaw_euler_rad;
  sub.jaw_translation_m = rig.jaw_translation_m;
  return f;
}

void ExpressionFitter::Evaluate(const Eigen::VectorXf& weights, Eigen::Matrix3Xf* full) const {
  Eigen::Matrix3Xf s;
  (void)rig::EvaluateRig(sub_, weights, &s);  // weights are checked by the callers
  if (full->cols() != mesh_->num_vertices()) full->setZero(3, mesh_->num_vertices());
  for (size_t i = 0; i < vertices_.size(); ++i) full->col(vertices_[i]) = s.col(i);
}

absl::StatusOr<ExpressionFit> ExpressionFitter::Fit(
    const Landmarks68& landmarks_px, int width, int height, const ExpressionFitOptions& options,
    const std::optional<Eigen::Isometry3d>& initial_pose,
    const std::optional<Eigen::VectorXf>& initial_weights) const {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(CheckLandmarks(landmarks_px, width, height));
  Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  if (initial_weights) {
    RETURN_IF_ERROR(rig::CheckWeights(*initial_weights));
    w = initial_weights->cwiseMax(0.f).cwiseMin(1.f);
  }
  const std::vector<int>& lms = options.rigid.landmarks;
  const int nl = static_cast<int>(lms.size());
  const double iod = InterOcularPx(landmarks_px);
  const double delta = options.rigid.huber_iod;

  // The rigid options with the calibrated marker offsets at jawOpen = wt[kJawOpen].
  RigidFitOptions rigid = options.rigid;
  if (options.weight_by_detector_noise) rigid.landmark_weight = options.calibration.LandmarkWeights();
  const LandmarkWeights68& weight = rigid.landmark_weight;
  const auto rigid_at = [&](const Eigen::VectorXf& wt) -> const RigidFitOptions& {
    rigid.marker_offsets = options.calibration.OffsetsAt(wt(rig::kJawOpen));
    return rigid;
  };
  Eigen::Matrix3Xf positions;
  Evaluate(w, &positions);
  ExpressionFit out;
  ASSIGN_OR_RETURN(out.pose, FitRigidPose(context_, *mesh_, positions, landmarks_px, width,
                                          height, rigid_at(w), initial_pose));
  // Head-frame positions of the used markers for weights `wt` (the jaw-contour picks fixed,
  // the calibration's offsets at wt's jawOpen added).
  const auto markers_at = [&](const Eigen::VectorXf& wt, Eigen::Matrix3Xf* scratch) {
    Evaluate(wt, scratch);
    const MarkerOffsets68 offsets = options.calibration.OffsetsAt(wt(rig::kJawOpen));
    std::vector<Eigen::Vector3d> m(nl);
    for (int i = 0; i < nl; ++i) {
      m[i] = head::EvalSurfacePoint(*scratch, out.pose.markers[lms[i]]) + offsets[lms[i]];
    }
    return m;
  };
  // Residuals / inter-ocular of those markers seen from `cam_from_head`.
  const auto project = [&](const std::vector<Eigen::Vector3d>& m,
                           const Eigen::Isometry3d& cam_from_head) {
    Eigen::VectorXd r(2 * nl);
    const render::Camera& cam = out.pose.camera;
    for (int i = 0; i < nl; ++i) {
      Eigen::Vector3d x = cam_from_head * m[i];
      x.z() = std::max(x.z(), 1e-6);
      r.segment<2>(2 * i) = weight[lms[i]] * (landmarks_px[lms[i]] - cam.ProjectCam(x)) / iod;
    }
    return r;
  };
  const auto residuals = [&](const Eigen::VectorXf& wt, const Eigen::Isometry3d& cam_from_head,
                             Eigen::Matrix3Xf* scratch) {
    return project(markers_at(wt, scratch), cam_from_head);
  };
  const Eigen::VectorXd prior = options.PriorPerShape();
  const auto cost = [&](const Eigen::VectorXd& r, const Eigen::VectorXf& wt) {
    const Eigen::VectorXd wd = wt.cast<double>();
    double c = 0.5 * wd.cwiseAbs2().dot(prior) + options.l1_prior * wd.sum();
    for (int i = 0; i < nl; ++i) c += Huber(r.segment<2>(2 * i).norm(), delta);
    return c;
  };
  // The pose after a step: a rotation (camera axes, radians) and a translation (metres) applied
  // on the left of cam_from_head.
  const auto moved = [](const Eigen::Isometry3d& pose, const Eigen::Vector3d& rot,
                        const Eigen::Vector3d& shift) {
    Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
    const double angle = rot.norm();
    if (angle > 0) d.linear() = Eigen::AngleAxisd(angle, rot / angle).toRotationMatrix();
    d.translation() = shift;
    return d * pose;
  };

  const int nw = rig::kNumArkitShapes;
  const int np = options.joint_pose ? 6 : 0;  // pose unknowns in the Gauss-Newton steps
  const int nu = nw + np;
  constexpr double kRotationStep = 1e-5;     // radians
  constexpr double kTranslationStep = 1e-6;  // metres
  Eigen::Matrix3Xf scratch = positions;
  for (int round = 0; round < options.rounds; ++round) {
    for (int step = 0; step < options.gauss_newton_steps; ++step) {
      const Eigen::Isometry3d pose = out.pose.camera.cam_from_world;
      const std::vector<Eigen::Vector3d> m0 = markers_at(w, &scratch);
      const Eigen::VectorXd r0 = project(m0, pose);
      const double c0 = cost(r0, w);
      Eigen::MatrixXd j(2 * nl, nu);  // d(prediction)/du = -d(residual)/du
      for (int k = 0; k < nw; ++k) {
        Eigen::VectorXf wk = w;
        const float h = static_cast<float>(options.jacobian_step);
        const float sign = w(k) + h <= 1.f ? 1.f : -1.f;  // stay inside [0, 1]
        wk(k) += sign * h;
        j.col(k) = (r0 - residuals(wk, pose, &scratch)) / (sign * h);
      }
      for (int k = 0; k < np; ++k) {
        Eigen::Vector3d rot = Eigen::Vector3d::Zero(), shift = Eigen::Vector3d::Zero();
        const double h = k < 3 ? kRotationStep : kTranslationStep;
        (k < 3 ? rot : shift)(k % 3) = h;
        j.col(nw + k) = (r0 - project(m0, moved(pose, rot, shift))) / h;  // same w: no rig
      }
      Eigen::VectorXd sw(2 * nl);
      for (int i = 0; i < nl; ++i) {
        const double rn = r0.segment<2>(2 * i).norm();
        sw.segment<2>(2 * i).setConstant(rn <= delta ? 1.0 : std::sqrt(delta / rn));
      }
      const Eigen::MatrixXd jw = sw.asDiagonal() * j;
      Eigen::MatrixXd a = jw.transpose() * jw;
      a.diagonal().head(nw) += prior;
      a.diagonal().array() += 1e-9;
      Eigen::VectorXd g = jw.transpose() * sw.cwiseProduct(r0);
      g.head(nw) -= prior.cwiseProduct(w.cast<double>()) +
                    Eigen::VectorXd::Constant(nw, options.l1_prior);
      // Projected Newton (Bertsekas): weights at a bound whose descent direction leaves
      // [0, 1] are held fixed, so the coupled others (and the pose) are solved without them.
      for (int k = 0; k < nw; ++k) {
        if ((w(k) <= 0.f && g(k) <= 0) || (w(k) >= 1.f && g(k) >= 0)) {
          a.row(k).setZero();
          a.col(k).setZero();
          a(k, k) = 1.0;
          g(k) = 0.0;
        }
      }
      const Eigen::VectorXd d = a.ldlt().solve(g);
      if (!d.allFinite()) break;
      // Projected step with backtracking: the bounds make the step a projection.
      bool improved = false;
      for (double alpha = 1.0; alpha > 1e-3 && !improved; alpha *= 0.5) {
        const Eigen::VectorXf trial =
            (w.cast<double>() + alpha * d.head(nw)).cwiseMax(0.0).cwiseMin(1.0).cast<float>();
        Eigen::Isometry3d trial_pose = pose;
        if (np > 0) {
          trial_pose = moved(pose, alpha * d.segment<3>(nw), alpha * d.segment<3>(nw + 3));
        }
        if (cost(residuals(trial, trial_pose, &scratch), trial) < c0) {
          w = trial;
          out.pose.camera.cam_from_world = trial_pose;
          improved = true;
        }
      }
      if (!improved) break;
    }
    Evaluate(w, &positions);
    ASSIGN_OR_RETURN(out.pose, FitRigidPose(context_, *mesh_, positions, landmarks_px, width,
                                            height, rigid_at(w),
                                            out.pose.camera.cam_from_world));
  }
  out.weights = w;
  return out;
}

}  // namespace avatar::fit

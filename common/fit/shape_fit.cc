#include "common/fit/shape_fit.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <Eigen/Cholesky>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/util/status_macros.h"

namespace avatar::fit {
namespace {

// Wendland C2 kernel on q = r / support: smooth (C2), positive definite, zero for q >= 1.
double Wendland(double q) {
  if (q >= 1.0) return 0.0;
  const double a = 1.0 - q;
  return a * a * a * a * (4.0 * q + 1.0);
}

double Huber(double r, double delta) {
  return r <= delta ? 0.5 * r * r : delta * (r - 0.5 * delta);
}

// positions(θ) = template + B θ with θ = (sx-1, sy-1, sz-1, field coefficients...).
struct DeformationModel {
  Eigen::Matrix3Xf template_positions;
  Eigen::MatrixXd basis;     // (3V) x P, row 3v+d is coordinate d of vertex v
  Eigen::MatrixXd reg;       // P x P: 0.5 θᵀ reg θ is the regulariser (Tikhonov + strain)

  int num_params() const { return static_cast<int>(basis.cols()); }
  Eigen::Matrix3Xf Positions(const Eigen::VectorXd& theta) const {
    const Eigen::VectorXd d = basis * theta;
    Eigen::Matrix3Xf p = template_positions;
    for (int v = 0; v < p.cols(); ++v) p.col(v) += d.segment<3>(3 * v).cast<float>();
    return p;
  }
  // Jacobian of a surface point's position with respect to θ (3 x P).
  Eigen::MatrixXd PointJacobian(const head::SurfacePoint& sp) const {
    Eigen::MatrixXd a = Eigen::MatrixXd::Zero(3, num_params());
    for (int k = 0; k < 3; ++k) {
      if (sp.weight[k] == 0.f) continue;
      a += sp.weight[k] * basis.middleRows(3 * sp.vertex[k], 3);
    }
    return a;
  }
};

absl::StatusOr<DeformationModel> BuildModel(const head::HeadMesh& mesh,
                                            const ShapeFitOptions& o) {
  const int nv = mesh.num_vertices();
  ASSIGN_OR_RETURN(auto markers, head::TemplateMarkers68(mesh));
  const double iod_m = (markers[36] - markers[45]).norm();
  const auto& mirror68 = head::MirroredLandmark68();
  const Eigen::Vector3d flip(-1.0, 1.0, 1.0);

  // Each anchor's coefficient (3-vector) as signed parameter entries. Symmetric: a pair
  // shares one 3-vector (X negated on the partner), a mid-plane anchor has X fixed at 0.
  struct Entry { int dim; int param; double sign; };
  std::array<std::vector<Entry>, head::kNumLandmarks68> entries;
  std::vector<int> param_dim = {0, 1, 2};  // the three scale parameters
  for (int j = 0; j < head::kNumLandmarks68; ++j) {
    const int m = mirror68[j];
    if (o.symmetric && m < j) {
      for (const Entry& e : entries[m]) {
        entries[j].push_back({e.dim, e.param, e.dim == 0 ? -e.sign : e.sign});
      }
      continue;
    }
    for (int d = 0; d < 3; ++d) {
      if (o.symmetric && m == j && d == 0) continue;
      entries[j].push_back({d, static_cast<int>(param_dim.size()), 1.0});
      param_dim.push_back(d);
    }
  }
  // Anchors made exactly mirror-symmetric so the field is too.
  std::array<Eigen::Vector3d, head::kNumLandmarks68> anchors;
  for (int j = 0; j < head::kNumLandmarks68; ++j) {
    anchors[j] = o.symmetric
                     ? Eigen::Vector3d(0.5 * (markers[j] + flip.cwiseProduct(markers[mirror68[j]])))
                     : markers[j];
  }

  DeformationModel model;
  model.template_positions = mesh.positions;
  const int np = static_cast<int>(param_dim.size());
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(3 * nv, np);
  for (int v = 0; v < nv; ++v) {
    const Eigen::Vector3d x = mesh.positions.col(v).cast<double>();
    for (int d = 0; d < 3; ++d) b(3 * v + d, d) = x(d);  // scale about the head origin
    for (int j = 0; j < head::kNumLandmarks68; ++j) {
      const double phi = Wendland((x - anchors[j]).norm() / o.rbf_radius_m);
      if (phi == 0.0) continue;
      for (const Entry& e : entries[j]) b(3 * v + e.dim, e.param) += e.sign * phi;
    }
  }
  if (o.symmetric) {  // exact symmetry on the mesh's mirror pairs (template asymmetries)
    Eigen::MatrixXd s = b;
    for (int v = 0; v < nv; ++v) {
      const int m = mesh.mirror[v];
      for (int d = 0; d < 3; ++d) {
        s.row(3 * v + d) = 0.5 * (b.row(3 * v + d) + flip(d) * b.row(3 * m + d));
      }
    }
    b.swap(s);
  }
  if (!mesh.weld.empty()) {  // seam duplicates move with their representative
    for (int v = 0; v < nv; ++v) {
      if (mesh.weld[v] != v) b.middleRows(3 * v, 3) = b.middleRows(3 * mesh.weld[v], 3).eval();
    }
  }
  model.basis.swap(b);
  model.reg = Eigen::MatrixXd::Zero(np, np);
  for (int p = 0; p < np; ++p) {
    if (p < 3) {
      model.reg(p, p) = o.lambda_scale * (p == 2 ? o.depth_lambda_factor : 1.0);
    } else {
      model.reg(p, p) = o.lambda_displacement / (iod_m * iod_m) *
                        (param_dim[p] == 2 ? o.depth_lambda_factor : 1.0);
    }
  }
  // Strain: rows (B_a - B_b) / |a - b| of the field columns for every edge the field reaches.
  const int nf = np - 3;
  std::vector<std::pair<int, int>> edges;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) {
      int a = mesh.triangles(k, t), c = mesh.triangles((k + 1) % 3, t);
      if (a > c) std::swap(a, c);
      edges.emplace_back(a, c);
    }
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  std::vector<std::pair<int, int>> reached;
  for (const auto& [a, c] : edges) {
    if ((mesh.positions.col(a) - mesh.positions.col(c)).norm() < 1e-6f) continue;
    if (model.basis.block(3 * a, 3, 3, nf).isZero(0.0) &&
        model.basis.block(3 * c, 3, 3, nf).isZero(0.0)) {
      continue;
    }
    reached.emplace_back(a, c);
  }
  if (!reached.empty()) {
    Eigen::MatrixXd d(3 * reached.size(), nf);
    for (size_t e = 0; e < reached.size(); ++e) {
      const auto [a, c] = reached[e];
      const double inv_len =
          1.0 / (mesh.positions.col(a) - mesh.positions.col(c)).cast<double>().norm();
      d.middleRows(3 * e, 3) =
          inv_len * (model.basis.block(3 * a, 3, 3, nf) - model.basis.block(3 * c, 3, 3, nf));
    }
    // 0.5 θᵀ reg θ = λ * mean strain², hence the factor 2.
    model.reg.bottomRightCorner(nf, nf).noalias() +=
        (2.0 * o.lambda_strain / reached.size()) * (d.transpose() * d);
  }
  return model;
}

struct FrameState {
  int index = 0;
  double iod_px = 1.0;
  double weight = 1.0;  // frame weight / total weight
  RigidFit fit;
};

// Data term (weighted mean over frames of Huber on residuals / inter-ocular) + Tikhonov,
// with poses and marker picks held fixed.
double TotalCost(const DeformationModel& model, const std::vector<FrameState>& frames,
                 const std::vector<FrameLandmarks>& input, const std::vector<int>& landmarks,
                 double delta, const Eigen::VectorXd& theta) {
  const Eigen::Matrix3Xf positions = model.Positions(theta);
  double cost = 0.5 * theta.dot(model.reg * theta);
  for (const FrameState& f : frames) {
    const Eigen::Isometry3d& pose = f.fit.camera.cam_from_world;
    for (int l : landmarks) {
      Eigen::Vector3d x = pose * head::EvalSurfacePoint(positions, f.fit.markers[l]);
      x.z() = std::max(x.z(), 1e-6);
      const double r = (input[f.index].landmarks_px[l] - f.fit.camera.ProjectCam(x)).norm();
      cost += f.weight * Huber(r / f.iod_px, delta);
    }
  }
  return cost;
}

// A few damped Gauss-Newton steps on θ with the projection linearised at the current shape.
void ShapeStep(const DeformationModel& model, const std::vector<FrameState>& frames,
               const std::vector<FrameLandmarks>& input, const ShapeFitOptions& o,
               Eigen::VectorXd* theta) {
  const std::vector<int>& landmarks = o.rigid.landmarks;
  const double delta = o.rigid.huber_iod;
  const int np = model.num_params();
  const int nl = static_cast<int>(landmarks.size());
  for (int step = 0; step < o.gauss_newton_steps; ++step) {
    const Eigen::Matrix3Xf positions = model.Positions(*theta);
    Eigen::MatrixXd h = Eigen::MatrixXd::Zero(np, np);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(np);
    Eigen::MatrixXd jf(2 * nl, np);  // one frame's sqrt-weighted Jacobian rows
    Eigen::VectorXd rf(2 * nl);
    for (const FrameState& f : frames) {
      const Eigen::Isometry3d& pose = f.fit.camera.cam_from_world;
      const render::Camera& cam = f.fit.camera;
      for (int i = 0; i < nl; ++i) {
        const head::SurfacePoint& sp = f.fit.markers[landmarks[i]];
        Eigen::Vector3d x = pose * head::EvalSurfacePoint(positions, sp);
        x.z() = std::max(x.z(), 1e-6);
        const Eigen::Vector2d r =
            (input[f.index].landmarks_px[landmarks[i]] - cam.ProjectCam(x)) / f.iod_px;
        const double rn = r.norm();
        const double w = f.weight * (rn <= delta ? 1.0 : delta / rn);
        const double sw = std::sqrt(w);
        const double iz = 1.0 / x.z();
        Eigen::Matrix<double, 2, 3> dproj;
        dproj << cam.fx * iz, 0, -cam.fx * x.x() * iz * iz, 0, cam.fy * iz,
            -cam.fy * x.y() * iz * iz;
        const Eigen::Matrix<double, 2, 3> dr = (sw / f.iod_px) * dproj * pose.linear();
        jf.middleRows(2 * i, 2).noalias() = dr * model.PointJacobian(sp);
        rf.segment<2>(2 * i) = sw * r;
      }
      h.selfadjointView<Eigen::Lower>().rankUpdate(jf.transpose());
      g.noalias() += jf.transpose() * rf;
    }
    h = h.selfadjointView<Eigen::Lower>();
    h += model.reg;
    g -= model.reg * *theta;
    const Eigen::VectorXd d = h.ldlt().solve(g);
    if (!d.allFinite()) return;
    // Backtracking: the linearisation (and the Huber weights) can overshoot.
    const double c0 = TotalCost(model, frames, input, landmarks, delta, *theta);
    double alpha = 1.0;
    bool improved = false;
    for (int k = 0; k < 6; ++k, alpha *= 0.5) {
      const Eigen::VectorXd trial = *theta + alpha * d;
      if (TotalCost(model, frames, input, landmarks, delta, trial) < c0) {
        *theta = trial;
        improved = true;
        break;
      }
    }
    if (!improved) return;
  }
}

void MeshHealth(const head::HeadMesh& mesh, const Eigen::Matrix3Xf& fitted, ShapeFitReport* r) {
  r->flipped_triangles = 0;
  r->min_edge_ratio = std::numeric_limits<double>::infinity();
  r->max_edge_ratio = 0.0;
  const Eigen::Matrix3Xf& p0 = mesh.positions;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    const Eigen::Vector3i tri = mesh.triangles.col(t);
    const Eigen::Vector3f n0 =
        (p0.col(tri(1)) - p0.col(tri(0))).cross(p0.col(tri(2)) - p0.col(tri(0)));
    const Eigen::Vector3f n1 =
        (fitted.col(tri(1)) - fitted.col(tri(0))).cross(fitted.col(tri(2)) - fitted.col(tri(0)));
    if (n0.norm() > 1e-10f && n0.dot(n1) <= 0) ++r->flipped_triangles;
    for (int k = 0; k < 3; ++k) {
      const int a = tri(k), b = tri((k + 1) % 3);
      const double l0 = (p0.col(a) - p0.col(b)).norm();
      if (l0 < 1e-6) continue;  // seam duplicates and collapsed edges
      const double ratio = (fitted.col(a) - fitted.col(b)).norm() / l0;
      r->min_edge_ratio = std::min(r->min_edge_ratio, ratio);
      r->max_edge_ratio = std::max(r->max_edge_ratio, ratio);
    }
  }
}

double MeanRmsIod(const std::vector<FrameState>& frames) {
  double s = 0;
  for (const FrameState& f : frames) s += f.fit.rms_iod;
  return frames.empty() ? 0.0 : s / frames.size();
}

}  // namespace

absl::Status ShapeFitOptions::Validate() const {
  RETURN_IF_ERROR(rigid.Validate());
  if (min_frames < 1) {
    return absl::InvalidArgumentError("ShapeFitOptions.min_frames must be >= 1");
  }
  if (rounds < 1 || gauss_newton_steps < 1) {
    return absl::InvalidArgumentError(
        "ShapeFitOptions.rounds and gauss_newton_steps must be >= 1");
  }
  if (!(rbf_radius_m > 0.005 && rbf_radius_m < 0.5)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ShapeFitOptions.rbf_radius_m must be in (0.005, 0.5) m, got ", rbf_radius_m));
  }
  if (!(lambda_displacement > 0) || !(lambda_scale > 0) || !(depth_lambda_factor > 0) ||
      !(lambda_strain >= 0)) {
    return absl::InvalidArgumentError(
        "ShapeFitOptions lambda_displacement, lambda_scale and depth_lambda_factor must be > 0 "
        "and lambda_strain >= 0");
  }
  if (!(max_frame_rms_iod > 0)) {
    return absl::InvalidArgumentError("ShapeFitOptions.max_frame_rms_iod must be > 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<ShapeFit> FitShape(const head::HeadMesh& mesh,
                                  const std::vector<FrameLandmarks>& frames,
                                  const ShapeFitOptions& options, const CancelToken* cancel,
                                  const ProgressFn& progress) {
  RETURN_IF_ERROR(options.Validate());
  if (static_cast<int>(frames.size()) < options.min_frames) {
    return absl::InvalidArgumentError(absl::StrCat(
        "FitShape needs at least ", options.min_frames, " frames, got ", frames.size()));
  }
  for (size_t i = 0; i < frames.size(); ++i) {
    absl::Status s = CheckLandmarks(frames[i].landmarks_px, frames[i].width, frames[i].height);
    if (!s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("frame ", i, ": ", s.message()));
    }
    if (!(frames[i].weight >= 0) || !std::isfinite(frames[i].weight)) {
      return absl::InvalidArgumentError(
          absl::StrCat("frame ", i, ": weight must be finite and >= 0"));
    }
  }
  const int nv = mesh.num_vertices();
  if (options.symmetric && static_cast<int>(mesh.mirror.size()) != nv) {
    return absl::InvalidArgumentError(
        "FitShape: mesh has no mirror table (needed for symmetric = true)");
  }
  if (!mesh.weld.empty() && static_cast<int>(mesh.weld.size()) != nv) {
    return absl::InvalidArgumentError("FitShape: mesh.weld size does not match the vertices");
  }
  ASSIGN_OR_RETURN(RigidFitContext context, RigidFitContext::Create(mesh));
  ASSIGN_OR_RETURN(DeformationModel model, BuildModel(mesh, options));

  ShapeFit out;
  out.report.frames_in = static_cast<int>(frames.size());
  out.frames.resize(frames.size());
  out.frame_used.assign(frames.size(), false);

  // Template fit: each frame's own best pose ("before").
  std::vector<FrameState> used;
  double total_weight = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    if (cancel) RETURN_IF_ERROR(cancel->Check());
    const FrameLandmarks& f = frames[i];
    ASSIGN_OR_RETURN(RigidFit fit, FitRigidPose(context, mesh, mesh.positions, f.landmarks_px,
                                                f.width, f.height, options.rigid));
    out.frames[i] = fit;
    if (fit.rms_iod > options.max_frame_rms_iod || f.weight == 0) continue;
    FrameState s;
    s.index = static_cast<int>(i);
    s.iod_px = InterOcularPx(f.landmarks_px);
    s.weight = f.weight;
    s.fit = fit;
    total_weight += f.weight;
    used.push_back(s);
  }
  if (static_cast<int>(used.size()) < options.min_frames) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "only %d of %d frames fit the template within rms/inter-ocular %.3g (need %d): "
        "landmarks look wrong",
        used.size(), frames.size(), options.max_frame_rms_iod, options.min_frames));
  }
  for (FrameState& s : used) s.weight /= total_weight;
  out.report.frames_used = static_cast<int>(used.size());
  out.report.rms_iod_before = MeanRmsIod(used);
  if (progress) progress(0.0, "template poses fitted");

  Eigen::VectorXd theta = Eigen::VectorXd::Zero(model.num_params());
  Eigen::Matrix3Xf positions = mesh.positions;
  for (int round = 0; round < options.rounds; ++round) {
    if (cancel) RETURN_IF_ERROR(cancel->Check());
    ShapeStep(model, used, frames, options, &theta);
    positions = model.Positions(theta);
    for (FrameState& s : used) {
      const FrameLandmarks& f = frames[s.index];
      ASSIGN_OR_RETURN(s.fit, FitRigidPose(context, mesh, positions, f.landmarks_px, f.width,
                                           f.height, options.rigid,
                                           s.fit.camera.cam_from_world));
    }
    if (progress) {
      progress(static_cast<double>(round + 1) / options.rounds,
               absl::StrFormat("round %d/%d: rms/iod %.4f", round + 1, options.rounds,
                               MeanRmsIod(used)));
    }
  }

  out.positions = positions;
  for (const FrameState& s : used) {
    out.frames[s.index] = s.fit;
    out.frame_used[s.index] = true;
  }
  out.report.rms_iod_after = MeanRmsIod(used);
  out.report.scale = Eigen::Vector3d::Ones() + theta.head<3>();
  const Eigen::VectorXd field = model.basis.rightCols(model.num_params() - 3) *
                                theta.tail(model.num_params() - 3);
  double sum = 0;
  for (int v = 0; v < nv; ++v) {
    const double d = (positions.col(v) - mesh.positions.col(v)).cast<double>().norm();
    sum += d;
    out.report.max_displacement_m = std::max(out.report.max_displacement_m, d);
    out.report.max_field_m = std::max(out.report.max_field_m, field.segment<3>(3 * v).norm());
  }
  out.report.mean_displacement_m = nv > 0 ? sum / nv : 0.0;
  MeshHealth(mesh, positions, &out.report);
  return out;
}

}  // namespace avatar::fit

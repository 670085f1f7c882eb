#include "common/fit/marker_calibration.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/numbers.h"
#include "absl/strings/strip.h"
#include "common/util/status_macros.h"

namespace avatar::fit {

MarkerCalibration::MarkerCalibration() {
  for (auto& v : constant) v.setZero();
  for (auto& v : per_jaw_open) v.setZero();
}

MarkerOffsets68 MarkerCalibration::OffsetsAt(double jaw_open) const {
  MarkerOffsets68 o;
  for (int k = 0; k < head::kNumLandmarks68; ++k) o[k] = constant[k] + jaw_open * per_jaw_open[k];
  return o;
}

bool MarkerCalibration::IsZero() const {
  for (int k = 0; k < head::kNumLandmarks68; ++k) {
    if (!constant[k].isZero(0) || !per_jaw_open[k].isZero(0) || noise_iod[k] != 0) return false;
  }
  return true;
}

bool MarkerCalibration::HasNoiseModel() const {
  return std::all_of(noise_iod.begin(), noise_iod.end(), [](double n) { return n > 0; });
}

LandmarkWeights68 MarkerCalibration::LandmarkWeights() const {
  LandmarkWeights68 w = EqualLandmarkWeights();
  if (!HasNoiseModel()) return w;  // unknown for some landmark: equal weights
  double mean = 0;
  for (double n : noise_iod) mean += n / head::kNumLandmarks68;
  for (int k = 0; k < head::kNumLandmarks68; ++k) w[k] = std::clamp(mean / noise_iod[k], 0.1, 10.0);
  return w;
}

std::string MarkerCalibration::ToText() const {
  std::ostringstream out;
  // 17 significant digits: the table reads back bit for bit, so a stage that reads an
  // earlier stage's table fits exactly what a run that calibrated in memory fits.
  out.precision(17);
  for (int k = 0; k < head::kNumLandmarks68; ++k) {
    out << k;
    for (int d = 0; d < 3; ++d) out << " " << constant[k][d];
    for (int d = 0; d < 3; ++d) out << " " << per_jaw_open[k][d];
    out << " " << noise_iod[k] << "\n";
  }
  return out.str();
}

absl::StatusOr<MarkerCalibration> MarkerCalibration::FromText(const std::string& text) {
  MarkerCalibration c;
  std::array<bool, head::kNumLandmarks68> seen{};
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_no;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    std::vector<absl::string_view> f = absl::StrSplit(line, ' ', absl::SkipEmpty());
    int k = -1;
    std::array<double, 7> v{};
    const int nv = static_cast<int>(f.size()) - 1;
    bool ok = (nv == 6 || nv == 7) && absl::SimpleAtoi(f[0], &k) && k >= 0 &&
              k < head::kNumLandmarks68 && !seen[k];
    for (int i = 0; ok && i < nv; ++i) ok = absl::SimpleAtod(f[i + 1], &v[i]) && std::isfinite(v[i]);
    if (ok && v[6] < 0) ok = false;
    if (!ok) {
      return absl::InvalidArgumentError(absl::StrCat(
          "marker calibration line ", line_no, ": want 'k cx cy cz jx jy jz [s]' with k in "
          "0..67 once and s >= 0, got '", line, "'"));
    }
    c.noise_iod[k] = v[6];
    seen[k] = true;
    c.constant[k] = Eigen::Vector3d(v[0], v[1], v[2]);
    c.per_jaw_open[k] = Eigen::Vector3d(v[3], v[4], v[5]);
  }
  for (int k = 0; k < head::kNumLandmarks68; ++k) {
    if (!seen[k]) {
      return absl::InvalidArgumentError(
          absl::StrCat("marker calibration has no line for landmark ", k));
    }
  }
  return c;
}

absl::Status MarkerCalibrationOptions::Validate() const {
  if (!(ridge >= 0) || !std::isfinite(ridge)) {
    return absl::InvalidArgumentError("MarkerCalibrationOptions.ridge must be finite and >= 0");
  }
  if (!(huber_iod > 0)) {
    return absl::InvalidArgumentError("MarkerCalibrationOptions.huber_iod must be > 0");
  }
  if (!(max_sample_rms_iod > 0)) {
    return absl::InvalidArgumentError("MarkerCalibrationOptions.max_sample_rms_iod must be > 0");
  }
  if (iterations < 1) {
    return absl::InvalidArgumentError("MarkerCalibrationOptions.iterations must be >= 1");
  }
  return absl::OkStatus();
}

namespace {

// A sample with its markers picked for the true pose.
struct Prepared {
  const MarkerCalibrationSample* sample;
  std::array<Eigen::Vector3d, head::kNumLandmarks68> marker;  // head frame
  double iod_px;
};

// RMS over the 68 of |detected - projected(marker + offset)| / IOD; adds each landmark's
// squared residual / IOD² to `sum_sq_iod` when given.
double RmsIod(const Prepared& p, const MarkerOffsets68& offsets,
              std::array<double, head::kNumLandmarks68>* sum_sq_iod = nullptr) {
  const render::Camera& cam = p.sample->camera;
  double sum = 0;
  for (int k = 0; k < head::kNumLandmarks68; ++k) {
    Eigen::Vector3d x = cam.cam_from_world * (p.marker[k] + offsets[k]);
    x.z() = std::max(x.z(), 1e-6);
    const double sq = (p.sample->detected_px[k] - cam.ProjectCam(x)).squaredNorm();
    sum += sq;
    if (sum_sq_iod != nullptr) (*sum_sq_iod)[k] += sq / (p.iod_px * p.iod_px);
  }
  return std::sqrt(sum / head::kNumLandmarks68) / p.iod_px;
}

}  // namespace

absl::StatusOr<MarkerCalibration> CalibrateMarkers(
    const RigidFitContext& context, const std::vector<MarkerCalibrationSample>& samples,
    const MarkerCalibrationOptions& options, MarkerCalibrationReport* report) {
  RETURN_IF_ERROR(options.Validate());
  MarkerCalibrationReport rep;
  rep.samples = static_cast<int>(samples.size());
  std::vector<Prepared> used;
  double iod_m = 0;
  const MarkerOffsets68 zero = ZeroMarkerOffsets();
  for (size_t i = 0; i < samples.size(); ++i) {
    const MarkerCalibrationSample& s = samples[i];
    RETURN_IF_ERROR(s.camera.Validate());
    RETURN_IF_ERROR(CheckLandmarks(s.detected_px, s.camera.width, s.camera.height));
    if (s.positions.cols() == 0 || !s.positions.allFinite() || !std::isfinite(s.jaw_open)) {
      return absl::InvalidArgumentError(
          absl::StrCat("calibration sample ", i, ": empty or non-finite positions/jaw_open"));
    }
    Prepared p;
    p.sample = &s;
    p.iod_px = InterOcularPx(s.detected_px);
    const auto markers = PickMarkers(context.jaw_rows, s.positions, s.camera);
    for (int k = 0; k < head::kNumLandmarks68; ++k) {
      p.marker[k] = head::EvalSurfacePoint(s.positions, markers[k]);
    }
    const double rms = RmsIod(p, zero);
    if (!(rms <= options.max_sample_rms_iod)) continue;  // the detector failed on this render
    rep.rms_iod_before += rms;
    iod_m += (p.marker[36] - p.marker[45]).norm();
    used.push_back(p);
  }
  rep.samples_used = static_cast<int>(used.size());
  if (used.size() < 10) {
    return absl::FailedPreconditionError(absl::StrCat(
        "marker calibration needs >= 10 renders where the detector found the face, got ",
        used.size(), " of ", samples.size()));
  }
  iod_m /= used.size();
  rep.rms_iod_before /= used.size();

  // Each landmark is independent: 6 unknowns (3 with jaw_dependent off), IRLS Gauss-Newton
  // with a ridge toward zero. Unknowns in metres; residuals in IOD of each sample.
  const int nu = options.jaw_dependent ? 6 : 3;
  const double ridge = options.ridge / (iod_m * iod_m);
  MarkerCalibration c;
  for (int k = 0; k < head::kNumLandmarks68; ++k) {
    Eigen::VectorXd theta = Eigen::VectorXd::Zero(nu);
    for (int it = 0; it < options.iterations; ++it) {
      Eigen::MatrixXd a = ridge * Eigen::MatrixXd::Identity(nu, nu);
      Eigen::VectorXd b = -ridge * theta;
      for (const Prepared& p : used) {
        const render::Camera& cam = p.sample->camera;
        const double wj = p.sample->jaw_open;
        Eigen::Vector3d offset = theta.head<3>();
        if (nu == 6) offset += wj * theta.tail<3>();
        Eigen::Vector3d x = cam.cam_from_world * (p.marker[k] + offset);
        x.z() = std::max(x.z(), 1e-6);
        const double iz = 1.0 / x.z();
        const Eigen::Vector2d r = (p.sample->detected_px[k] - cam.ProjectCam(x)) / p.iod_px;
        Eigen::Matrix<double, 2, 3> dproj;
        dproj << cam.fx * iz, 0, -cam.fx * x.x() * iz * iz, 0, cam.fy * iz,
            -cam.fy * x.y() * iz * iz;
        const Eigen::Matrix<double, 2, 3> j3 = dproj * cam.cam_from_world.linear() / p.iod_px;
        Eigen::MatrixXd j(2, nu);
        j.leftCols<3>() = j3;
        if (nu == 6) j.rightCols<3>() = wj * j3;
        const double rn = r.norm();
        const double w = rn <= options.huber_iod ? 1.0 : options.huber_iod / rn;
        a.noalias() += w * j.transpose() * j;
        b.noalias() += w * j.transpose() * r;
      }
      const Eigen::VectorXd step = a.ldlt().solve(b);
      if (!step.allFinite()) break;
      theta += step;
    }
    c.constant[k] = theta.head<3>();
    if (nu == 6) c.per_jaw_open[k] = theta.tail<3>();
  }
  // What the calibrated markers still miss, overall and per landmark (the noise model).
  std::array<double, head::kNumLandmarks68> sum_sq{};
  for (const Prepared& p : used) {
    rep.rms_iod_after += RmsIod(p, c.OffsetsAt(p.sample->jaw_open), &sum_sq);
  }
  rep.rms_iod_after /= used.size();
  for (int k = 0; k < head::kNumLandmarks68; ++k) {
    // A floor of 0.1 % of the IOD: no landmark is exact, and weights stay bounded.
    c.noise_iod[k] = std::max(std::sqrt(sum_sq[k] / used.size()), 1e-3);
  }
  if (report != nullptr) *report = rep;
  return c;
}

}  // namespace avatar::fit

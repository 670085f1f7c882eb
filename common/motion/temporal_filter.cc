#include "common/motion/temporal_filter.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"

namespace avatar::motion {
namespace {

// Adds multiples of 360 so that consecutive angles differ by at most 180 degrees.
std::vector<double> Unwrap(std::vector<double> deg) {
  for (size_t i = 1; i < deg.size(); ++i) {
    const double d = deg[i] - deg[i - 1];
    deg[i] -= 360.0 * std::round(d / 360.0);
  }
  return deg;
}

double WrapDeg(double deg) {
  double w = std::fmod(deg, 360.0);
  if (w > 180.0) w -= 360.0;
  if (w <= -180.0) w += 360.0;
  return w;
}

// Smooths frames [begin, end) of one run.
void SmoothRun(std::vector<FrameSolve>& f, size_t begin, size_t end, double pose_sigma_frames,
               double weights_sigma_frames, double truncate) {
  const size_t n = end - begin;
  std::vector<double> x(n);
  auto smooth_field = [&](auto get, auto set, double sigma, bool angle) {
    if (sigma <= 0) return;
    for (size_t i = 0; i < n; ++i) x[i] = get(f[begin + i]);
    if (angle) x = Unwrap(x);
    const std::vector<double> y = GaussianSmooth(x, sigma, truncate);
    for (size_t i = 0; i < n; ++i) set(f[begin + i], angle ? WrapDeg(y[i]) : y[i]);
  };
  smooth_field([](const FrameSolve& s) { return s.pitch_deg; },
               [](FrameSolve& s, double v) { s.pitch_deg = v; }, pose_sigma_frames, true);
  smooth_field([](const FrameSolve& s) { return s.yaw_deg; },
               [](FrameSolve& s, double v) { s.yaw_deg = v; }, pose_sigma_frames, true);
  smooth_field([](const FrameSolve& s) { return s.roll_deg; },
               [](FrameSolve& s, double v) { s.roll_deg = v; }, pose_sigma_frames, true);
  for (int a = 0; a < 3; ++a) {
    smooth_field([a](const FrameSolve& s) { return s.translation_m[a]; },
                 [a](FrameSolve& s, double v) { s.translation_m[a] = v; }, pose_sigma_frames,
                 false);
  }
  for (int w = 0; w < kNumWeights; ++w) {
    // A convex combination of [0, 1] values stays in [0, 1]; the clamp only guards rounding.
    smooth_field([w](const FrameSolve& s) { return static_cast<double>(s.weights[w]); },
                 [w](FrameSolve& s, double v) {
                   s.weights[w] = static_cast<float>(std::clamp(v, 0.0, 1.0));
                 },
                 weights_sigma_frames, false);
  }
}

}  // namespace

TemporalFilterOptions TemporalFilterOptions::Uniform(double sigma_frames) {
  TemporalFilterOptions o;
  o.pose_sigma_frames = o.weights_sigma_frames = sigma_frames;
  return o;
}

absl::Status TemporalFilterOptions::Validate() const {
  if (!(pose_sigma_frames >= 0 && pose_sigma_frames <= 100)) {
    return absl::InvalidArgumentError(
        absl::StrCat("pose_sigma_frames must be in [0, 100], got ", pose_sigma_frames));
  }
  if (!(weights_sigma_frames >= 0 && weights_sigma_frames <= 100)) {
    return absl::InvalidArgumentError(
        absl::StrCat("weights_sigma_frames must be in [0, 100], got ", weights_sigma_frames));
  }
  if (!(truncate_sigmas >= 1 && truncate_sigmas <= 6)) {
    return absl::InvalidArgumentError(
        absl::StrCat("truncate_sigmas must be in [1, 6], got ", truncate_sigmas));
  }
  return absl::OkStatus();
}

std::vector<double> GaussianSmooth(const std::vector<double>& x, double sigma_frames,
                                   double truncate_sigmas) {
  if (!(sigma_frames > 0) || x.size() < 2) return x;
  const int radius = std::max(1, static_cast<int>(std::ceil(truncate_sigmas * sigma_frames)));
  std::vector<double> g(2 * radius + 1);
  for (int k = -radius; k <= radius; ++k) {
    g[k + radius] = std::exp(-0.5 * (k / sigma_frames) * (k / sigma_frames));
  }
  const int n = static_cast<int>(x.size());
  std::vector<double> y(n);
  for (int i = 0; i < n; ++i) {
    // Gaussian-weighted least-squares line through the window, evaluated at its centre. For a
    // full (symmetric) window the slope term vanishes and this is the plain Gaussian mean;
    // where a run end cuts the window it removes the lag a one-sided mean would have.
    double s0 = 0, s1 = 0, s2 = 0, t0 = 0, t1 = 0;
    const int lo = std::max(-radius, -i), hi = std::min(radius, n - 1 - i);
    for (int k = lo; k <= hi; ++k) {
      const double w = g[k + radius];
      s0 += w;
      s1 += w * k;
      s2 += w * k * k;
      t0 += w * x[i + k];
      t1 += w * k * x[i + k];
    }
    const double det = s0 * s2 - s1 * s1;
    y[i] = (lo == -hi || det <= 1e-12 * s0 * s0) ? t0 / s0 : (s2 * t0 - s1 * t1) / det;
  }
  return y;
}

absl::Status SmoothPerformance(Performance* performance, const TemporalFilterOptions& options) {
  if (performance == nullptr) return absl::InvalidArgumentError("performance is null");
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(performance->Validate());
  const double pose_sigma = options.pose_sigma_frames;
  const double weights_sigma = options.weights_sigma_frames;
  std::vector<FrameSolve>& f = performance->frames;
  size_t i = 0;
  while (i < f.size()) {
    if (!f[i].face_found) {
      ++i;
      continue;
    }
    size_t end = i;
    while (end < f.size() && f[end].face_found) ++end;
    SmoothRun(f, i, end, pose_sigma, weights_sigma, options.truncate_sigmas);
    i = end;
  }
  return absl::OkStatus();
}

}  // namespace avatar::motion

// Calibration of the 68 marker definitions (head/landmarks68.h) to a landmark detector.
//
// The markers are hand-placed points of the MediaPipe surface; the detector (dlib's 68-point
// predictor) has its own notion of each point, and the two disagree systematically: on renders
// of the rig at KNOWN pose and weights, dlib puts the lower lip ~0.06 inter-ocular distances
// (IOD) above the rig's marker when the jaw is wide open and the jaw line ~0.1 IOD higher at
// the cheeks. A landmark solve can only absorb such a disagreement by moving pose or weights
// (jawOpen reads ~0.15 on a closed jaw and ~0.6 on a fully open one).
//
// The calibration is a per-landmark offset in the head frame, linear in jawOpen:
//   X_k(w) = marker_k(S(w)) + constant_k + w_jawOpen * per_jaw_open_k,
// estimated by robust least squares on detections in renders with known parameters
// (CalibrateMarkers). The offsets ride with the head, so one table serves every pose.
//
// Most of the disagreement belongs to the textured head, not to the detector: a captured
// texture paints the subject's lips and eyes where they fell on the mesh, a few millimetres
// off the markers. A table fitted on renders of one subject's texture made the fits of
// another's worse (docs/PERFORMANCE.md), so a calibration is per head + texture: render THAT
// avatar (`motion_eval calibrate-markers`), never a shipped table.
//
// The same renders give the detector's noise per landmark: the RMS of what the calibrated
// markers still miss. dlib's points differ in it by ~10× (the eye corners ~0.007 IOD, the
// jaw line at the cheeks ~0.07, the lower lip ~0.05), and a fit that weights every point
// alike lets the noisiest decide the expression (LandmarkWeights; docs/PERFORMANCE.md,
// session 11).
#ifndef AVATAR_COMMON_FIT_MARKER_CALIBRATION_H_
#define AVATAR_COMMON_FIT_MARKER_CALIBRATION_H_

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "common/fit/rigid_fit.h"
#include "common/render/camera.h"

namespace avatar::fit {

struct MarkerCalibration {
  // Head-frame offsets (metres) of each marker: constant and per unit of jawOpen.
  std::array<Eigen::Vector3d, head::kNumLandmarks68> constant;
  std::array<Eigen::Vector3d, head::kNumLandmarks68> per_jaw_open;
  // The detector's RMS error per landmark with the calibrated markers (fraction of the
  // inter-ocular distance); all 0 = unknown.
  std::array<double, head::kNumLandmarks68> noise_iod{};

  MarkerCalibration();  // all zero: the plain marker definitions
  // constant + jaw_open * per_jaw_open.
  MarkerOffsets68 OffsetsAt(double jaw_open) const;
  bool IsZero() const;  // no offsets and no noise model
  // The detector's error is known for every landmark (all noise_iod > 0).
  bool HasNoiseModel() const;
  // Residual weights for the fitters: mean noise / this landmark's noise (the detector's
  // noise model: each squared residual over its variance, scaled to keep the cost's units),
  // clamped to [0.1, 10]; all 1 when the noise is unknown.
  LandmarkWeights68 LandmarkWeights() const;
  // One line per landmark "k cx cy cz jx jy jz s" (offsets in metres, s = noise_iod);
  // FromText parses it back, and the older 7-field lines without s (noise unknown).
  // INVALID_ARGUMENT on a malformed table: every landmark exactly once, s >= 0.
  std::string ToText() const;
  static absl::StatusOr<MarkerCalibration> FromText(const std::string& text);
};

// One render with known parameters and the detector's landmarks on it.
struct MarkerCalibrationSample {
  render::Camera camera;        // intrinsics and the true cam_from_head (cam_from_world)
  Eigen::Matrix3Xf positions;   // the rig's S(w) at the true weights (full mesh)
  double jaw_open = 0;          // the true jawOpen weight
  Landmarks68 detected_px;
};

struct MarkerCalibrationOptions {
  // Ridge on the offsets, in units of the template's inter-ocular distance squared, against
  // the data term (sum over samples of squared residuals / detected IOD).
  double ridge = 0.5;
  // Huber threshold on a residual (fraction of the detected IOD).
  double huber_iod = 0.05;
  // Samples whose detection disagrees with the true markers by more than this RMS (fraction
  // of IOD, before calibration) are detector failures and are dropped.
  double max_sample_rms_iod = 0.2;
  // Fit the jawOpen-dependent part (else only the constant offsets).
  bool jaw_dependent = true;
  int iterations = 4;  // IRLS / re-linearisation rounds
  absl::Status Validate() const;
};

struct MarkerCalibrationReport {
  int samples = 0;        // given
  int samples_used = 0;   // after dropping detector failures
  double rms_iod_before = 0;  // mean over used samples of RMS |detected - marker| / IOD
  double rms_iod_after = 0;   // same with the calibrated markers
};

// Fits the offsets. `context` must come from the mesh `positions` belong to (the jaw line is
// picked on each sample's silhouette, as the fitters do). INVALID_ARGUMENT for bad options or
// samples (size mismatch, non-finite); FAILED_PRECONDITION when fewer than 10 samples survive.
absl::StatusOr<MarkerCalibration> CalibrateMarkers(
    const RigidFitContext& context, const std::vector<MarkerCalibrationSample>& samples,
    const MarkerCalibrationOptions& options = {}, MarkerCalibrationReport* report = nullptr);

}  // namespace avatar::fit

#endif  // AVATAR_COMMON_FIT_MARKER_CALIBRATION_H_

// Zero-phase temporal smoothing of a motion capture: removes the per-frame jitter of the
// landmark/IR solves (pose angles, translation, 52 weights) without lagging the motion and
// without smoothing across frames where the face was lost.
#ifndef AVATAR_COMMON_MOTION_TEMPORAL_FILTER_H_
#define AVATAR_COMMON_MOTION_TEMPORAL_FILTER_H_

#include <vector>

#include "absl/status/status.h"
#include "common/motion/performance.h"

namespace avatar::motion {

// Gaussian kernel in time, applied separately to each run of consecutive face frames.
// Why a Gaussian: it is symmetric (zero phase: no lag, unlike a causal one-pole or One-Euro
// filter) and positive (every output is a convex combination of inputs, so weights stay in
// [0, 1] and a mouth opening never overshoots or rings, unlike Savitzky-Golay or a
// forward-backward Butterworth). Its -3 dB cutoff is 0.1325 * fps / sigma_frames Hz. Where
// a run end cuts the kernel, a Gaussian-weighted local line replaces the mean (no lag at the
// ends, no padding that would invent motion); only there can a weight need clamping.
struct TemporalFilterOptions {
  // Strength in frames (the clip's own sampling, like TrackMotion's
  // temporal_smoothing_frames). At 25 fps sigma = 1 frame has its cutoff at 3.3 Hz.
  // Pose (angles and translation) Gaussian sigma. 1 frame (40 ms at 25 fps, cutoff 3.3 Hz):
  // on the landmark solver it cut still-face jitter 4.3x (0.21 -> 0.05 deg/frame) with no
  // pose-MAE change on motion_eval's fast synthetic clips; 1.5 frames cut it 7x but added
  // up to 0.08 deg of pose MAE there (it flattens fast head turns).
  double pose_sigma_frames = 1.0;
  // Weights sigma: lips move fast in speech; at 1 frame a mouth-opening step is spread over
  // about +-1 frame (test: no frame 2+ frames from the step moves by more than 10 %).
  double weights_sigma_frames = 1.0;
  // The kernel spans +-truncate_sigmas * sigma (at least one frame each side when sigma > 0).
  double truncate_sigmas = 3.0;
  // Both sigmas the same (e.g. from one user-facing "smoothing in frames" setting).
  static TemporalFilterOptions Uniform(double sigma_frames);
  // Sigmas in [0, 100] frames (0 disables that part); truncate_sigmas in [1, 6].
  absl::Status Validate() const;
};

// Smooths every run of consecutive face_found frames in place (frame index as time: the
// clip is assumed uniformly sampled). Lost frames and times are untouched; a run of one
// frame is unchanged. Angles are unwrapped within a run before smoothing and wrapped back to
// (-180, 180]. INVALID_ARGUMENT for bad options or a performance failing Validate().
absl::Status SmoothPerformance(Performance* performance, const TemporalFilterOptions& options = {});

// The Gaussian smoothing of one uniformly sampled sequence (exposed for tests and tools):
// out[i] = sum_k g(k) x[i+k] / sum_k g(k) where the whole kernel fits; near the ends the
// value at i of the g-weighted least-squares line through the samples in the kernel.
// Constants and straight lines pass unchanged everywhere.
std::vector<double> GaussianSmooth(const std::vector<double>& x, double sigma_frames,
                                   double truncate_sigmas = 3.0);

}  // namespace avatar::motion

#endif  // AVATAR_COMMON_MOTION_TEMPORAL_FILTER_H_

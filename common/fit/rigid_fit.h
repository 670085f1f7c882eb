// Perspective rigid pose of the head model from 68 image landmarks (METHOD.md §5.1 stage 1):
// a pinhole with an assumed horizontal field of view, SQPnP start, then Huber-weighted
// Levenberg-Marquardt with the sliding jaw contour re-picked between iterations.
#ifndef AVATAR_COMMON_FIT_RIGID_FIT_H_
#define AVATAR_COMMON_FIT_RIGID_FIT_H_

#include <array>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"
#include "common/head/landmarks68.h"
#include "common/render/camera.h"

namespace avatar::fit {

using Landmarks68 = std::array<Eigen::Vector2d, head::kNumLandmarks68>;
// Head-frame offsets (metres) added to the 68 markers (a detector calibration,
// marker_calibration.h).
using MarkerOffsets68 = std::array<Eigen::Vector3d, head::kNumLandmarks68>;
MarkerOffsets68 ZeroMarkerOffsets();
using LandmarkWeights68 = std::array<double, head::kNumLandmarks68>;
LandmarkWeights68 EqualLandmarkWeights();  // all 1

// Landmark subsets (dlib indices).
// Rigid-only: the 13 expression-stable points (nose + eye corners), brows 17-26 and the eye
// lids 37,38,40,41,43,44,46,47 — 31 points; excludes the jaw line (slides, and moves with the
// mouth) and the lips. Brows and lids move a little with expression; Huber weights absorb it.
std::vector<int> RigidLandmarks();
// All 68.
std::vector<int> AllLandmarks();
// All 68 without the inner lips 60-67 (mouth opening varies even on "neutral" frames).
std::vector<int> AllButInnerLips();

struct RigidFitOptions {
  // Horizontal field of view of the assumed pinhole (principal point at the image centre,
  // square pixels). Typical phone/webcam video is 40-70°; the pose barely depends on it.
  double fov_x_deg = 40.0;
  // Landmarks used in the fit (dlib indices, each 0-67, no duplicates). Jaw points (0-16)
  // here are re-picked on the silhouette for the current pose.
  std::vector<int> landmarks = RigidLandmarks();
  // Huber threshold as a fraction of the landmarks' inter-ocular distance (36-45): residuals
  // beyond it get weight delta/|r| (dlib's typical error is ~2-3 % of that distance).
  double huber_iod = 0.04;
  int max_iterations = 20;            // Levenberg-Marquardt iterations
  // Stop when the relative cost decrease of an accepted step is below this.
  double tolerance = 1e-7;
  // Re-pick the jaw contour every this many iterations (1 = every iteration).
  int jaw_repick_every = 2;
  // Added to each marker before projection; zero = the plain definitions. The expression
  // fitter sets it from its calibration at the current jawOpen.
  MarkerOffsets68 marker_offsets = ZeroMarkerOffsets();
  // Residual weight of each landmark, in (0, 100] (1 = equal): about the mean detector error
  // over this landmark's, so the cost is the detector's noise model. The expression fitter
  // sets it from its calibration (MarkerCalibration::LandmarkWeights).
  LandmarkWeights68 landmark_weight = EqualLandmarkWeights();
  absl::Status Validate() const;
};

struct RigidFit {
  // Intrinsics from fov_x_deg and the image size; cam_from_world = cam_from_head.
  render::Camera camera;
  double rms_px = 0.0;   // RMS landmark distance (pixels) over options.landmarks
  double rms_iod = 0.0;  // rms_px / inter-ocular distance of the input landmarks (36-45)
  // Observed minus projected marker (pixels) for all 68 (jaw as picked for the final pose).
  Landmarks68 residual_px;
  // The 68 markers used for the final pose (head frame): frontal points + the picked jaw.
  std::array<head::SurfacePoint, head::kNumLandmarks68> markers;
  int iterations = 0;
};

// Precomputed, pose-independent data for fitting a given mesh topology (the jaw rows):
// build once, reuse for every frame.
struct RigidFitContext {
  head::JawContourRows jaw_rows;
  static absl::StatusOr<RigidFitContext> Create(const head::HeadMesh& mesh);
};

// Fits cam_from_head for `positions` (same topology as `mesh`, e.g. a personalised shape).
// `initial`: a starting cam_from_head (e.g. the previous frame's); without it SQPnP on the
// frontal markers gives the start. INVALID_ARGUMENT for a zero-size image, non-finite
// landmarks, bad options or positions that do not match the mesh.
absl::StatusOr<RigidFit> FitRigidPose(const head::HeadMesh& mesh,
                                      const Eigen::Matrix3Xf& positions,
                                      const Landmarks68& landmarks_px, int width, int height,
                                      const RigidFitOptions& options = {},
                                      const std::optional<Eigen::Isometry3d>& initial = {});
// Same with a prebuilt context (saves ~the jaw-row construction per call).
absl::StatusOr<RigidFit> FitRigidPose(const RigidFitContext& context,
                                      const head::HeadMesh& mesh,
                                      const Eigen::Matrix3Xf& positions,
                                      const Landmarks68& landmarks_px, int width, int height,
                                      const RigidFitOptions& options = {},
                                      const std::optional<Eigen::Isometry3d>& initial = {});

// Shared helpers (also used by the shape fit).
// INVALID_ARGUMENT unless all 68 points are finite and the image size is positive.
absl::Status CheckLandmarks(const Landmarks68& landmarks_px, int width, int height);
// Distance between the outer eye corners 36 and 45 (pixels).
double InterOcularPx(const Landmarks68& landmarks_px);
// The 68 surface points for a view: frontal definition + jaw picked on the silhouette of
// `positions` seen along `camera`'s axis (orthographic, as head::PosedMarkers68).
std::array<head::SurfacePoint, head::kNumLandmarks68> PickMarkers(
    const head::JawContourRows& rows, const Eigen::Matrix3Xf& positions,
    const render::Camera& camera);

}  // namespace avatar::fit

#endif  // AVATAR_COMMON_FIT_RIGID_FIT_H_

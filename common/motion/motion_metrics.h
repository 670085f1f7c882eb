// Accuracy and stability numbers for a motion capture (issue #7 evaluation): a solved
// Performance against a synthetic ground truth, frame-to-frame jitter of one Performance, and
// the reprojection error of a solve against detected 68-point landmarks.
#ifndef AVATAR_COMMON_MOTION_MOTION_METRICS_H_
#define AVATAR_COMMON_MOTION_MOTION_METRICS_H_

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/fit/marker_calibration.h"
#include "common/fit/rigid_fit.h"
#include "common/head/head_mesh.h"
#include "common/head/landmarks68.h"
#include "common/motion/performance.h"
#include "common/render/image.h"
#include "common/rig/rig.h"

namespace avatar::motion {

struct TruthComparison {
  int frames = 0;    // frames in each performance (they must match)
  int compared = 0;  // frames where both have a face; every mean below is over these
  int lost = 0;      // truth has a face, the solve has none
  int spurious = 0;  // the solve has a face where the truth has none
  // Pose: per frame e = (|d pitch| + |d yaw| + |d roll|) / 3 in degrees; mean and max of e,
  // and the per-angle means.
  double pose_mae_deg = 0;
  double pose_max_deg = 0;
  double pitch_mae_deg = 0, yaw_mae_deg = 0, roll_mae_deg = 0;
  double jaw_open_mae = 0;  // mean |d jawOpen| (weight units, [0, 1])
  double jaw_open_bias = 0;  // mean (solved - truth) jawOpen: the part of the MAE that is bias
  // Mean truth jawOpen: the jaw_open_mae of a solver that always answers 0 (context for it).
  double truth_jaw_open_mean = 0;
  // Mean over frames of the RMS over the 52 weights of the difference.
  double weights_rmse = 0;
  // Largest |time_s difference| between matched frames (seconds): a sanity check that the
  // frames of the solve are the frames of the truth.
  double max_time_offset_s = 0;
};

// Compares frame i of `solved` with frame i of `truth`. INVALID_ARGUMENT when the frame
// counts differ, when a performance fails Validate(), or when matched frames are more than
// half a frame period (of truth.fps) apart in time (the clip was resampled or trimmed).
absl::StatusOr<TruthComparison> CompareToTruth(const Performance& truth,
                                               const Performance& solved);

struct JitterStats {
  int pairs = 0;  // consecutive frame pairs (i, i+1) that both have a face
  // Mean over pairs of the RMS over the 52 weights of w(i+1) - w(i).
  double weights_rms_change = 0;
  // Mean over pairs of (|d pitch| + |d yaw| + |d roll|) / 3, degrees.
  double angle_change_deg = 0;
  // Mean over pairs of |d translation_m| (metres).
  double translation_change_m = 0;
};

// Frame-to-frame change of one performance. On a still-face clip every change is jitter.
// Zero pairs (all zeros) when no two consecutive frames have a face. INVALID_ARGUMENT when
// the performance fails Validate().
absl::StatusOr<JitterStats> Jitter(const Performance& performance);

// How far a segmentation swap D_S(E(crop)) follows its input over a clip (issue #7's
// inverse rendering and regressor read it): swaps[i] and renders[i] are frame i's swap and
// the T_seg render of that frame's reference solve (e.g. the landmark solve), all the same
// size and channel count, in the same aligned crop.
struct SwapFollowing {
  int frames = 0;
  // Per-pixel standard deviation across frames, mean over pixels and channels.
  double swap_spread = 0;
  double render_spread = 0;
  // Mean over frames and pixels of |swap - its frame's render|^2 (channels summed), and of
  // |swap - mean swap|^2. A swap that ignores its input varies less than the renders and sits
  // nearer the mean swap than its own frame's render.
  double swap_to_render_mse = 0;
  double swap_to_mean_swap_mse = 0;
};
// Accumulates SwapFollowing one frame at a time (per-pixel running mean and variance), so a
// long clip needs memory for one image, not for all of them.
class SwapFollowingMeter {
 public:
  // INVALID_ARGUMENT for an empty image, or one whose size differs from the first swap's;
  // `frame` (the count so far) names it in the message.
  absl::Status Add(const render::ImageF& swap, const render::ImageF& render);
  // INVALID_ARGUMENT before the first Add.
  absl::StatusOr<SwapFollowing> Result() const;

 private:
  int frames_ = 0;
  int width_ = 0, height_ = 0, channels_ = 0;
  std::vector<double> mean_swap_, m2_swap_, mean_render_, m2_render_;  // Welford, per value
  double to_render_ = 0;  // sum of |swap - render|^2
};
// The same over whole vectors. INVALID_ARGUMENT for no frames, unequal counts, or images of
// different sizes.
absl::StatusOr<SwapFollowing> MeasureSwapFollowing(const std::vector<render::ImageF>& swaps,
                                                   const std::vector<render::ImageF>& renders);

// cam_from_head of a performance pose for a frontal camera (x right, y down, looking down
// +Z): diag(1, -1, -1) * parent_from_head. Same as services/motion CameraFromPose, which the
// solve stage inverts with PoseFromCamera; repeated here so this library needs no service.
Eigen::Isometry3d CamFromHeadOfPose(const FrameSolve& frame);

struct LandmarkReprojectionResult {
  double rms_px = 0;   // RMS over the used landmarks of |detected - projected| (pixels)
  double rms_iod = 0;  // rms_px / inter-ocular distance of the detected landmarks (36-45)
  double iod_px = 0;   // that inter-ocular distance (pixels)
  // detected - projected (pixels) for every landmark; zero for those not in the used set.
  fit::Landmarks68 residual_px;
};

// Builds the rig's jaw contour rows once, so a whole clip can be scored cheaply.
class LandmarkReprojector {
 public:
  // INVALID_ARGUMENT if the rig does not match the mesh or the mesh has no MediaPipe
  // vertices. mesh and rig must outlive the reprojector.
  static absl::StatusOr<LandmarkReprojector> Create(const head::HeadMesh& mesh,
                                                    const rig::Rig& rig);

  // Poses S(w) of the frame, projects the fitter's 68 markers (jaw picked on the silhouette
  // for this pose, fit::PickMarkers) through Camera::FromFov(width, height, fov_x_deg,
  // CamFromHeadOfPose(frame)) and compares with `detected_px`. `landmarks`: the dlib indices
  // used (default all 68, as fit::ExpressionFitOptions). INVALID_ARGUMENT for a frame
  // without a face, bad landmarks/size/fov/indices, or a marker behind the camera.
  // `calibration` (may be null: plain markers) moves each marker as the landmark fitter did
  // (fit/marker_calibration.h, at the frame's jawOpen).
  absl::StatusOr<LandmarkReprojectionResult> Evaluate(
      const FrameSolve& frame, int width, int height, double fov_x_deg,
      const fit::Landmarks68& detected_px,
      const std::vector<int>& landmarks = fit::AllLandmarks(),
      const fit::MarkerCalibration* calibration = nullptr) const;

 private:
  LandmarkReprojector(const head::HeadMesh& mesh, const rig::Rig& rig) : mesh_(&mesh), rig_(&rig) {}
  const head::HeadMesh* mesh_;
  const rig::Rig* rig_;
  head::JawContourRows jaw_rows_;
};

// One-shot form of LandmarkReprojector (builds the jaw rows per call).
absl::StatusOr<LandmarkReprojectionResult> LandmarkReprojection(
    const head::HeadMesh& mesh, const rig::Rig& rig, const FrameSolve& frame, int width,
    int height, double fov_x_deg, const fit::Landmarks68& detected_px);

}  // namespace avatar::motion

#endif  // AVATAR_COMMON_MOTION_MOTION_METRICS_H_

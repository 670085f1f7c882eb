// Per-frame expression capture from 68 landmarks (issue #7's landmark solver): ARKit-52
// weights of the rig (common/rig, EvaluateRig) within [0, 1] with an L2 prior, alternating
// with the perspective rigid pose of rigid_fit.h.
#ifndef AVATAR_COMMON_FIT_EXPRESSION_FIT_H_
#define AVATAR_COMMON_FIT_EXPRESSION_FIT_H_

#include <optional>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/fit/marker_calibration.h"
#include "common/fit/rigid_fit.h"
#include "common/head/head_mesh.h"
#include "common/rig/rig.h"

namespace avatar::fit {

struct ExpressionFitOptions {
  // Pose fit between weight solves; its landmark set is the weights' data term too.
  // Default: all 68 (expression lives in the mouth and the jaw line).
  RigidFitOptions rigid = [] {
    RigidFitOptions o;
    o.landmarks = AllLandmarks();
    return o;
  }();
  // L2 prior weight on w, against the data term (sum of squared residuals / inter-ocular):
  // unobservable shapes (cheekPuff, tongueOut, eye gaze) stay near 0.
  double prior = 1e-2;
  // The L2 prior on jawOpen alone, same units; < 0: `prior`. jawOpen moves the chin, the
  // jaw line and both lips, so it is observed far better than the shapes the prior is for.
  double jaw_open_prior = -1;
  // L1 prior weight on w (w >= 0, so it is l1_prior * sum(w)), same units: favours few active
  // shapes over many small ones that explain the detector's noise. 0 = off (the default: on
  // renders of an avatar, 3e-3 with the L2 prior at 3e-3 lowered jawOpen MAE by 0.003-0.007
  // and raised the 52-weight RMSE by 0.005-0.009; docs/PERFORMANCE.md, session 11).
  double l1_prior = 0.0;
  int rounds = 4;               // pose, then weights, alternations
  // The Gauss-Newton steps solve the head pose together with the weights (6 more unknowns)
  // instead of holding it at the last pose fit: jaw opening and head pitch/distance move the
  // same landmarks, and alternating between them converges slowly (under-reads jawOpen).
  bool joint_pose = true;
  int gauss_newton_steps = 5;   // projected Gauss-Newton steps on w per round
  double jacobian_step = 1e-3;  // finite-difference step on each weight
  // Detector calibration of the markers for this head (marker_calibration.h), applied at the
  // current jawOpen in every pose and weight step (it overrides rigid.marker_offsets).
  // Default all zero: the plain marker definitions.
  MarkerCalibration calibration;
  // Weight each landmark's residual by the calibration's noise model
  // (MarkerCalibration::LandmarkWeights; equal weights when it has none), in the pose fits
  // too (it overrides rigid.landmark_weight).
  bool weight_by_detector_noise = true;
  absl::Status Validate() const;
  // The L2 prior weight of each weight (kNumArkitShapes, ArkitShape order).
  Eigen::VectorXd PriorPerShape() const;
};

struct ExpressionFit {
  Eigen::VectorXf weights;  // kNumArkitShapes, ArkitShape order, each in [0, 1]
  RigidFit pose;            // cam_from_head of the posed, expressive head; rms over the set
};

// Holds the rig restricted to the vertices the 68 markers can use (frontal points and the
// jaw rows), so one evaluation costs microseconds. Build once per rig; Fit is const.
class ExpressionFitter {
 public:
  // INVALID_ARGUMENT if the rig does not match the mesh.
  static absl::StatusOr<ExpressionFitter> Create(const head::HeadMesh& mesh, const rig::Rig& rig);

  // INVALID_ARGUMENT for bad landmarks/size/options; `initial_weights` (52, e.g. the last
  // frame's) and `initial_pose` warm-start a track.
  absl::StatusOr<ExpressionFit> Fit(const Landmarks68& landmarks_px, int width, int height,
                                    const ExpressionFitOptions& options = {},
                                    const std::optional<Eigen::Isometry3d>& initial_pose = {},
                                    const std::optional<Eigen::VectorXf>& initial_weights =
                                        {}) const;

  // S(w) on the restricted vertices, scattered into a full-size matrix (other columns 0).
  void Evaluate(const Eigen::VectorXf& weights, Eigen::Matrix3Xf* full) const;

 private:
  const head::HeadMesh* mesh_ = nullptr;
  RigidFitContext context_;
  rig::Rig sub_;             // the rig on `vertices_` only
  std::vector<int> vertices_;  // full-mesh indices of the restricted vertices
};

}  // namespace avatar::fit

#endif  // AVATAR_COMMON_FIT_EXPRESSION_FIT_H_

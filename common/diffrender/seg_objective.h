// The inverse-rendering objective of METHOD.md §8: L(p, w) = mean over pixels of
// m(x) |F_seg(p, w)(x) - target(x)|^2, with F_seg the soft render of the posed rig
// P_rigid(p) S(w) in the flat region colours (T_seg), and its exact gradients with respect to
// the 6 pose parameters and the 52 ARKit weights (analytic, jaw skinning included).
#ifndef AVATAR_COMMON_DIFFRENDER_SEG_OBJECTIVE_H_
#define AVATAR_COMMON_DIFFRENDER_SEG_OBJECTIVE_H_

#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SparseCore>
#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/diffrender/soft_raster.h"
#include "common/head/head_mesh.h"
#include "common/head/landmarks68.h"
#include "common/render/camera.h"
#include "common/render/image.h"
#include "common/rig/rig.h"

namespace avatar::diffrender {

// Rigid head pose p: [pitch, yaw, roll] in radians, composed as in rig::HeadPoseFromEuler
// (R = Ry(yaw) Rx(pitch) Rz(roll)), then world_from_head's translation [tx, ty, tz] in metres.
using PoseParams = Eigen::Matrix<double, 6, 1>;
PoseParams PoseFromDegrees(double pitch_deg, double yaw_deg, double roll_deg,
                           const Eigen::Vector3d& translation_m = Eigen::Vector3d::Zero());
Eigen::Isometry3d WorldFromHead(const PoseParams& pose);

// Flat T_seg colours per triangle: head::RegionColor(triangle_region) / 255.
Eigen::Matrix3Xf SegTriangleColors(const head::HeadMesh& mesh);

// A decoder's output as a target: CV_8UC3 BGR (divided by 255) or CV_32FC3 BGR (as is) to an
// RGB float image. INVALID_ARGUMENT for an empty image, another type, or non-finite floats.
absl::StatusOr<render::ImageF> ImageFromBgr(const cv::Mat& bgr);

// An optional landmark term of the objective (the "landmark anchor"), for K markers:
//   weight / K * sum_k |pi(X_k) - target_px_k|^2 / scale_px^2,
//   X_k = cam_from_head (sum_j b_kj S(w)_(v_kj) + c_k + jawOpen * j_k),
// marker k a surface point of the posed rig moved by a head-frame offset linear in jawOpen
// (a detector calibration: fit::MarkerCalibration's constant c and per_jaw_open j), pi the
// objective's camera. It keeps a solve where detected landmarks put the face when the
// segmentation target is wrong in places (a deepfake's swap).
struct LandmarkAnchor {
  std::vector<head::SurfacePoint> markers;
  std::vector<Eigen::Vector2d> target_px;            // one per marker, the camera's pixels
  std::vector<Eigen::Vector3d> offset_constant;      // empty (zero) or one per marker, metres
  std::vector<Eigen::Vector3d> offset_per_jaw_open;  // empty (zero) or one per marker
  // Empty (all 1) or one per marker, >= 0: marker k's residual is scaled by it (its squared
  // miss by its square), e.g. fit::MarkerCalibration::LandmarkWeights, the detector's noise.
  std::vector<double> marker_weight;
  double scale_px = 1;  // normaliser, e.g. the targets' inter-ocular distance in pixels
  double weight = 0;    // 0: no landmark term
  // The landmark fit's priors on the weights, in its units (fit::ExpressionFitOptions::
  // PriorPerShape and l1_prior): adds weight / K * (sum_j prior_j w_j^2 + 2 l1_prior sum_j w_j).
  // The landmark part of the objective is then 2 weight / K times the fit's cost
  // (0.5 sum_k |r_k|^2 + 0.5 sum_j prior_j w_j^2 + l1_prior sum_j w_j, r_k the weighted miss
  // over scale_px) and, without the image term, has the fit's minimum (up to the fit's Huber
  // weighting of misses beyond its threshold). prior: empty (none) or one per ARKit shape.
  Eigen::VectorXd prior;
  double l1_prior = 0;
  // INVALID_ARGUMENT for mismatched sizes, a vertex outside [0, num_vertices), non-finite
  // values, scale_px <= 0, weight < 0, a prior of another size or < 0, l1_prior < 0 or a
  // marker_weight < 0.
  absl::Status Validate(int num_vertices) const;
};

struct SegEvaluation {
  double loss = 0;           // segmentation term + landmark term
  double landmark_loss = 0;  // the landmark term alone (0 without an anchor)
  PoseParams grad_pose = PoseParams::Zero();  // dL/dp, units of PoseParams
  Eigen::VectorXd grad_weights;               // dL/dw, kNumArkitShapes entries
  render::ImageF image;                       // F_seg(p, w)
};

class SegObjective {
 public:
  // rig and mesh (triangles and regions) must outlive the objective. The camera's
  // cam_from_world places the world frame, in which P_rigid(p) puts the head.
  static absl::StatusOr<std::unique_ptr<SegObjective>> Create(
      const rig::Rig& rig, const head::HeadMesh& mesh, const render::Camera& camera,
      const SoftRasterOptions& options = {});

  // target: camera-sized, 3 channels (RGB in [0, 1] like SegTriangleColors). mask (may be
  // null: all ones): 1 channel, non-negative weights, not all zero.
  absl::Status SetTarget(const render::ImageF& target, const render::ImageF* mask = nullptr);

  // Adds the landmark term to every later Evaluate (weight 0 or no markers: removes it).
  absl::Status SetLandmarkAnchor(const LandmarkAnchor& anchor);

  // Loss (and, when with_gradient, its gradients) at pose p and weights w (clamped to
  // [0, 1] as the rig does; the gradient is that of the clamped rig at the clamped point).
  absl::Status Evaluate(const PoseParams& pose, const Eigen::VectorXf& weights,
                        bool with_gradient, SegEvaluation* out);

  // S(w) in the head frame, double precision (same formula as rig::EvaluateRig).
  absl::Status EvaluateShape(const Eigen::VectorXf& weights, Eigen::Matrix3Xd* shape_head);

  // dL/dw given dL/dS (g_shape: 3 x V, head frame) at weights w: the delta columns plus
  // the jaw rotation (Euler-angle chain rule) and translation terms, analytic.
  absl::Status WeightGradient(const Eigen::VectorXf& weights, const Eigen::Matrix3Xd& g_shape,
                              Eigen::VectorXd* grad_weights);

  const render::Camera& camera() const { return camera_; }
  const SoftRasterOptions& options() const { return options_; }
  void set_options(const SoftRasterOptions& options) { options_ = options; }

 private:
  SegObjective() = default;
  bool HasWeightPrior() const { return anchor_.prior.size() != 0 || anchor_.l1_prior > 0; }
  const rig::Rig* rig_ = nullptr;
  const head::HeadMesh* mesh_ = nullptr;
  render::Camera camera_;
  SoftRasterOptions options_;
  Eigen::Matrix3Xf colors_;
  Eigen::SparseMatrix<double> deltas_;
  Eigen::VectorXd neutral_;
  render::ImageF target_, mask_;
  double mask_sum_ = 0;
  LandmarkAnchor anchor_;
  SoftRasterizer raster_;
  // Scratch.
  Eigen::VectorXd pre_skin_;
  Eigen::Matrix3Xd shape_, cam_points_, d_cam_, marker_head_, marker_grad_cam_;
  render::ImageF d_image_;
};

}  // namespace avatar::diffrender

#endif  // AVATAR_COMMON_DIFFRENDER_SEG_OBJECTIVE_H_

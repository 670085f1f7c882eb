// Pose feature math (METHOD.md §1, paper §3): similarity alignment of 2D landmarks by SVD
// (Umeyama) and the least-squares pitch/yaw of the template's 3D markers under weak
// perspective. Also the rotation convention every caller shares (HeadRotation).
#ifndef AVATAR_COMMON_FACE_POSE_FIT_H_
#define AVATAR_COMMON_FACE_POSE_FIT_H_

#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "common/face/face_template.h"

namespace avatar::face {

// 2D similarity x_dst = scale * R * x_src + t, as a 2x3 matrix [scale*R | t].
using Similarity2d = Eigen::Matrix<double, 2, 3>;

// Least-squares similarity dst_from_src (Umeyama 1991: SVD of the 2x2 cross-covariance).
// Needs >= 2 distinct points; INVALID_ARGUMENT otherwise.
absl::StatusOr<Similarity2d> FitSimilarity(const std::vector<Eigen::Vector2d>& src,
                                           const std::vector<Eigen::Vector2d>& dst);
Eigen::Vector2d Apply(const Similarity2d& t, const Eigen::Vector2d& x);
Similarity2d Invert(const Similarity2d& t);
// Composition: (a ∘ b)(x) = a(b(x)).
Similarity2d Compose(const Similarity2d& a, const Similarity2d& b);

// cam_from_head rotation for a head pose, in the head frame of face_template.h:
//   yaw_deg > 0   the nose turns toward image right (+x): the subject turns to their left;
//   pitch_deg > 0 the nose turns up in the image (-y): the subject looks up;
//   roll_deg > 0  in-plane rotation, clockwise as seen in the (y-down) image.
// R = Rz(roll) * Ry(-yaw) * Rx(-pitch): pitch first, then yaw about the vertical, then roll.
Eigen::Matrix3d HeadRotation(double pitch_deg, double yaw_deg, double roll_deg = 0.0);

// Weak-perspective (scaled orthographic) image of head-frame points:
// x_image = scale * (first two rows of R) * X + t. This is the pose-fit model.
struct WeakPerspectivePose {
  double pitch_deg = 0.0;
  double yaw_deg = 0.0;
  double roll_deg = 0.0;
  double scale = 1.0;  // image units per head unit (px/mm for landmarks in pixels)
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
};
Eigen::Vector2d ProjectWeakPerspective(const WeakPerspectivePose& pose, const Eigen::Vector3d& X);

struct PoseFitOptions {
  int max_iterations = 30;      // Levenberg-Marquardt iterations per start
  // Yaw starting points (degrees); the best final residual wins. Several starts avoid the
  // local minimum on the wrong side at large yaw.
  std::vector<double> yaw_starts_deg = {-40.0, 0.0, 40.0};
  absl::Status Validate() const;
};

struct PoseFitResult {
  double pitch_deg = 0.0;
  double yaw_deg = 0.0;
  double roll_deg = 0.0;  // in-plane angle in the image (alignment rotation included)
  // RMS distance between aligned landmarks and projected markers over the 13 stable
  // points, in template units (mm): how face-like the landmark configuration is.
  double rms_residual = 0.0;
  // template_from_image similarity of the first step (aligned = it applied to landmarks).
  Similarity2d template_from_image = Similarity2d::Zero();
};

// f_pose: (1) similarity-align the 13 stable landmarks (kStableIndices) to the template's
// frontal 2D landmarks; (2) least squares over (pitch, yaw, roll, scale, tx, ty) of the
// weak-perspective projection of the template's 3D markers onto the aligned points
// (Levenberg-Marquardt, numeric Jacobian). Roll/scale/t absorb what the similarity step
// left; pitch and yaw are the feature.
absl::StatusOr<PoseFitResult> FitPose(const Landmarks2d& landmarks_image,
                                      const FaceTemplate& face_template,
                                      const PoseFitOptions& options = {});

}  // namespace avatar::face

#endif  // AVATAR_COMMON_FACE_POSE_FIT_H_

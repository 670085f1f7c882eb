// The three per-image features of METHOD.md §1 (paper §3): f_pose (pitch, yaw),
// f_lighting (nose-tip crop as a 4x3 RGB grid) and f_expression (part groups aligned to
// the template). Works from landmarks, detected or projected from known geometry.
#ifndef AVATAR_COMMON_FACE_FEATURES_H_
#define AVATAR_COMMON_FACE_FEATURES_H_

#include <array>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "common/face/face_template.h"
#include "common/face/pose_fit.h"
#include "opencv2/core.hpp"

namespace avatar::face {

// Lighting grid: 4 columns x 3 rows (wider than tall, like the nose-tip region), RGB.
inline constexpr int kLightingCols = 4;
inline constexpr int kLightingRows = 3;
inline constexpr int kLightingSize = kLightingCols * kLightingRows * 3;  // 36

struct FaceFeatures {
  double pitch_deg = 0.0;  // f_pose
  double yaw_deg = 0.0;
  double roll_deg = 0.0;           // by-product of the pose fit, not a tree feature
  double pose_rms_residual = 0.0;  // template units (mm); see PoseFitResult
  // f_lighting: row-major cells (row 0 = top), each (r, g, b) in [0, 1].
  std::array<float, kLightingSize> lighting{};
  // f_expression: for each ExpressionPartGroups() group in order, its landmarks after
  // similarity alignment to the template group, minus the template group (mm): 0 = the
  // template's neutral shape. Size ExpressionFeatureSize().
  std::vector<float> expression;
};

// The three tree levels of METHOD.md §2 in order (pose (2), lighting (36), expression
// (84)), as float vectors for avatar_curation's TreeInput::Add / Query.
std::vector<Eigen::VectorXf> TreeLevels(const FaceFeatures& f);
inline constexpr char kTreeLevelNames[3][12] = {"pose", "lighting", "expression"};

struct LightingOptions {
  // Nose-tip crop size in template units (mm), centred on landmark 30 and rotated upright
  // with the face: covers the tip and the alae (nose width ~35 mm).
  double crop_width_mm = 36.0;
  double crop_height_mm = 27.0;
  absl::Status Validate() const;
};

// f_lighting from an 8-bit BGR (or gray) image. image_from_template: the similarity that
// maps template 2D coordinates (mm) to the image (inverse of the pose fit's first step).
absl::StatusOr<std::array<float, kLightingSize>> ComputeLighting(
    const cv::Mat& image, const Landmarks2d& landmarks_image,
    const Similarity2d& image_from_template, const LightingOptions& options = {});

// f_expression from landmarks.
absl::StatusOr<std::vector<float>> ComputeExpression(const Landmarks2d& landmarks_image,
                                                     const FaceTemplate& face_template);

// All three features from an image and its landmarks (the detector path). image may be
// empty: lighting is then all zeros.
absl::StatusOr<FaceFeatures> ComputeFeatures(const cv::Mat& image, const Landmarks2d& landmarks_image,
                                             const FaceTemplate& face_template,
                                             const LightingOptions& lighting = {});

// Features of a synthetic render from its known geometry instead of the detector: the
// renderer's projected 68 markers (pixels of `render`) and the pose it rendered at.
// f_pose is the known (pitch, yaw); expression and lighting come from the projected
// markers (lighting from `render` if not empty). This lets renders query a real tree.
absl::StatusOr<FaceFeatures> FeaturesFromKnownGeometry(const cv::Mat& render,
                                                       const Landmarks2d& projected_markers,
                                                       double pitch_deg, double yaw_deg,
                                                       const FaceTemplate& face_template,
                                                       const LightingOptions& lighting = {});

// Pinhole projection of head-frame markers, for renders and tests: x_cam = R X + t with
// R = HeadRotation(pitch, yaw, roll), then u = fx x/z + cx, v = fy y/z + cy.
struct PinholeView {
  double pitch_deg = 0, yaw_deg = 0, roll_deg = 0;
  Eigen::Vector3d t_cam_from_head{0, 0, 600};  // mm; the head 60 cm in front of the camera
  double fx = 1000, fy = 1000, cx = 320, cy = 240;
};
Landmarks2d ProjectPinhole(const Markers3d& markers_head, const PinholeView& view);

}  // namespace avatar::face

#endif  // AVATAR_COMMON_FACE_FEATURES_H_

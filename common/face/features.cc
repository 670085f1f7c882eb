// f_pose / f_lighting / f_expression (see features.h).
#include "common/face/features.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "opencv2/imgproc.hpp"

namespace avatar::face {

std::vector<Eigen::VectorXf> TreeLevels(const FaceFeatures& f) {
  std::vector<Eigen::VectorXf> out(3);
  out[0] = Eigen::Vector2f(static_cast<float>(f.pitch_deg), static_cast<float>(f.yaw_deg));
  out[1] = Eigen::Map<const Eigen::VectorXf>(f.lighting.data(), kLightingSize);
  out[2] = Eigen::Map<const Eigen::VectorXf>(f.expression.data(), f.expression.size());
  return out;
}

absl::Status LightingOptions::Validate() const {
  if (!(crop_width_mm > 0) || !(crop_height_mm > 0)) {
    return absl::InvalidArgumentError("LightingOptions: crop size must be > 0 mm");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::array<float, kLightingSize>> ComputeLighting(
    const cv::Mat& image, const Landmarks2d& landmarks_image,
    const Similarity2d& image_from_template, const LightingOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3)) {
    return absl::InvalidArgumentError("lighting feature needs an 8-bit gray or BGR image");
  }
  // Sample a small upright patch first (8x the grid), then area-average down to the grid,
  // so every grid cell is a mean over its whole region rather than one pixel.
  constexpr int kOversample = 8;
  const int w = kLightingCols * kOversample, h = kLightingRows * kOversample;
  const double s = image_from_template.leftCols<2>().col(0).norm();  // px per mm
  if (!(s > 0)) return absl::InvalidArgumentError("lighting feature: degenerate alignment");
  const Eigen::Matrix2d rot = image_from_template.leftCols<2>() / s;
  // patch pixel (u, v) -> image: centre + s * rot * ((u - w/2) * cw, (v - h/2) * ch).
  const double cw = options.crop_width_mm / w, ch = options.crop_height_mm / h;
  Eigen::Matrix<double, 2, 3> image_from_patch;
  image_from_patch.col(0) = s * rot.col(0) * cw;
  image_from_patch.col(1) = s * rot.col(1) * ch;
  image_from_patch.col(2) = landmarks_image[30] - image_from_patch.col(0) * (0.5 * w - 0.5) -
                            image_from_patch.col(1) * (0.5 * h - 0.5);
  cv::Mat M(2, 3, CV_64F);
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c) M.at<double>(r, c) = image_from_patch(r, c);
  cv::Mat patch, grid;
  cv::warpAffine(image, patch, M, cv::Size(w, h), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                 cv::BORDER_REPLICATE);
  cv::resize(patch, grid, cv::Size(kLightingCols, kLightingRows), 0, 0, cv::INTER_AREA);
  std::array<float, kLightingSize> out{};
  for (int r = 0; r < kLightingRows; ++r) {
    for (int c = 0; c < kLightingCols; ++c) {
      float* cell = &out[(r * kLightingCols + c) * 3];
      if (grid.channels() == 1) {
        cell[0] = cell[1] = cell[2] = grid.at<uint8_t>(r, c) / 255.0f;
      } else {
        const cv::Vec3b bgr = grid.at<cv::Vec3b>(r, c);
        cell[0] = bgr[2] / 255.0f;
        cell[1] = bgr[1] / 255.0f;
        cell[2] = bgr[0] / 255.0f;
      }
    }
  }
  return out;
}

absl::StatusOr<std::vector<float>> ComputeExpression(const Landmarks2d& landmarks_image,
                                                     const FaceTemplate& face_template) {
  std::vector<float> out;
  out.reserve(ExpressionFeatureSize());
  for (const PartGroup& g : ExpressionPartGroups()) {
    std::vector<Eigen::Vector2d> src, dst;
    for (int i : g.indices) {
      src.push_back(landmarks_image[i]);
      dst.push_back(face_template.markers_head[i].head<2>());
    }
    absl::StatusOr<Similarity2d> template_from_image = FitSimilarity(src, dst);
    if (!template_from_image.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("expression group ", g.name, ": ",
                                                     template_from_image.status().message()));
    }
    for (size_t k = 0; k < src.size(); ++k) {
      const Eigen::Vector2d d = Apply(*template_from_image, src[k]) - dst[k];
      out.push_back(static_cast<float>(d.x()));
      out.push_back(static_cast<float>(d.y()));
    }
  }
  return out;
}

absl::StatusOr<FaceFeatures> ComputeFeatures(const cv::Mat& image, const Landmarks2d& landmarks_image,
                                             const FaceTemplate& face_template,
                                             const LightingOptions& lighting) {
  absl::StatusOr<PoseFitResult> pose = FitPose(landmarks_image, face_template);
  if (!pose.ok()) return pose.status();
  FaceFeatures f;
  f.pitch_deg = pose->pitch_deg;
  f.yaw_deg = pose->yaw_deg;
  f.roll_deg = pose->roll_deg;
  f.pose_rms_residual = pose->rms_residual;
  absl::StatusOr<std::vector<float>> expression = ComputeExpression(landmarks_image, face_template);
  if (!expression.ok()) return expression.status();
  f.expression = *std::move(expression);
  if (!image.empty()) {
    absl::StatusOr<std::array<float, kLightingSize>> l =
        ComputeLighting(image, landmarks_image, Invert(pose->template_from_image), lighting);
    if (!l.ok()) return l.status();
    f.lighting = *l;
  }
  return f;
}

absl::StatusOr<FaceFeatures> FeaturesFromKnownGeometry(const cv::Mat& render,
                                                       const Landmarks2d& projected_markers,
                                                       double pitch_deg, double yaw_deg,
                                                       const FaceTemplate& face_template,
                                                       const LightingOptions& lighting) {
  // Same path as a detected image, then the pose is replaced by the exact one.
  absl::StatusOr<FaceFeatures> f = ComputeFeatures(render, projected_markers, face_template, lighting);
  if (!f.ok()) return f.status();
  f->pitch_deg = pitch_deg;
  f->yaw_deg = yaw_deg;
  return f;
}

Landmarks2d ProjectPinhole(const Markers3d& markers_head, const PinholeView& view) {
  const Eigen::Matrix3d R = HeadRotation(view.pitch_deg, view.yaw_deg, view.roll_deg);
  Landmarks2d out;
  for (int i = 0; i < kNumLandmarks; ++i) {
    const Eigen::Vector3d x = R * markers_head[i] + view.t_cam_from_head;
    out[i] = {view.fx * x.x() / x.z() + view.cx, view.fy * x.y() / x.z() + view.cy};
  }
  return out;
}

}  // namespace avatar::face

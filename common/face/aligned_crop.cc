// Aligned crops and input normalisation (see aligned_crop.h).
#include "common/face/aligned_crop.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <vector>

#include "absl/strings/str_cat.h"
#include "opencv2/imgproc.hpp"

namespace avatar::face {

bool IsSupportedCropSize(int size_px) {
  return size_px == 64 || size_px == 128 || size_px == 256 || size_px == 384;
}

absl::Status CropOptions::Validate() const {
  if (!IsSupportedCropSize(size_px)) {
    return absl::InvalidArgumentError(
        absl::StrCat("crop size ", size_px, " px is not one of 64, 128, 256, 384"));
  }
  if (!(margin_factor >= 1.0 && margin_factor <= 4.0)) {
    return absl::InvalidArgumentError("CropOptions.margin_factor must be in [1, 4]");
  }
  return absl::OkStatus();
}

absl::StatusOr<AlignedCrop> MakeAlignedCrop(const cv::Mat& image, const Landmarks2d& landmarks_image,
                                            const FaceTemplate& face_template,
                                            const CropOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (image.empty()) return absl::InvalidArgumentError("aligned crop: empty image");
  // crop_from_template: the template's 2D landmark bounding box, centred, its longer side
  // = size / margin_factor.
  const Landmarks2d frontal = face_template.Frontal2d();
  Eigen::Vector2d lo = frontal[0], hi = frontal[0];
  for (const auto& p : frontal) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const double extent = (hi - lo).maxCoeff();
  const double s = options.size_px / (options.margin_factor * extent);
  const Eigen::Vector2d centre = 0.5 * (lo + hi);
  Similarity2d crop_from_template;
  crop_from_template << s, 0, 0.5 * (options.size_px - 1) - s * centre.x(),  //
      0, s, 0.5 * (options.size_px - 1) - s * centre.y();
  std::vector<Eigen::Vector2d> src, dst;
  for (int i : kStableIndices) {
    src.push_back(frontal[i]);
    dst.push_back(landmarks_image[i]);
  }
  absl::StatusOr<Similarity2d> image_from_template = FitSimilarity(src, dst);
  if (!image_from_template.ok()) return image_from_template.status();
  AlignedCrop out;
  out.image_from_crop = Compose(*image_from_template, Invert(crop_from_template));
  cv::Mat M(2, 3, CV_64F);
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c) M.at<double>(r, c) = out.image_from_crop(r, c);
  try {
    cv::warpAffine(image, out.image, M, cv::Size(options.size_px, options.size_px),
                   cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("aligned crop: OpenCV: ", e.what()));
  }
  return out;
}

Landmarks2d LandmarksInCrop(const Landmarks2d& image_px, const Similarity2d& image_from_crop) {
  const Similarity2d crop_from_image = Invert(image_from_crop);
  Landmarks2d out;
  for (int k = 0; k < kNumLandmarks; ++k) {
    out[k] = crop_from_image.leftCols<2>() * image_px[k] + crop_from_image.col(2);
  }
  return out;
}

cv::Mat EyesMouthMask(const Landmarks2d& crop_px, int size_px, double grow_iod) {
  cv::Mat mask = cv::Mat::zeros(size_px, size_px, CV_8UC1);
  for (const Eigen::Vector2d& p : crop_px) {
    if (!p.allFinite()) return mask;
  }
  // Polygon vertices in 1/16 px (cv::fillPoly's shift), pixel centres at integers.
  constexpr int kShift = 4;
  auto polygon = [&](int first, int last) {
    std::vector<cv::Point> pts;
    for (int k = first; k <= last; ++k) {
      pts.emplace_back(static_cast<int>(std::lround(crop_px[k].x() * (1 << kShift))),
                       static_cast<int>(std::lround(crop_px[k].y() * (1 << kShift))));
    }
    return pts;
  };
  const std::vector<std::vector<cv::Point>> parts = {polygon(36, 41), polygon(42, 47),
                                                     polygon(48, 59)};
  cv::fillPoly(mask, parts, cv::Scalar(255), cv::LINE_8, kShift);
  const Eigen::Vector2d left = (crop_px[36] + crop_px[39]) / 2;
  const Eigen::Vector2d right = (crop_px[42] + crop_px[45]) / 2;
  const int grow = static_cast<int>(std::lround(grow_iod * (right - left).norm()));
  if (grow > 0) {
    const cv::Mat kernel =
        cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * grow + 1, 2 * grow + 1));
    cv::dilate(mask, mask, kernel);
  }
  return mask;
}

double LaplacianVariance(const cv::Mat& gray) {
  cv::Mat lap;
  cv::Laplacian(gray, lap, CV_32F);
  cv::Scalar mean, stddev;
  cv::meanStdDev(lap, mean, stddev);
  return stddev[0] * stddev[0];
}

absl::Status NormalizeImage(const cv::Mat& in, cv::Mat* bgr8, cv::Mat* gray8, std::string* note) {
  note->clear();
  if (in.empty()) return absl::InvalidArgumentError("empty image");
  try {
    cv::Mat m8;
    switch (in.depth()) {
      case CV_8U:
        m8 = in;
        break;
      case CV_16U:
        in.convertTo(m8, CV_8U, 1.0 / 257.0);
        *note = "converted 16-bit to 8-bit";
        break;
      case CV_32F:
      case CV_64F:
        in.convertTo(m8, CV_8U, 255.0);
        *note = "converted float to 8-bit";
        break;
      default:
        return absl::InvalidArgumentError(
            absl::StrCat("unsupported pixel depth (OpenCV depth ", in.depth(), ")"));
    }
    auto append = [note](const char* s) {
      if (!note->empty()) *note += "; ";
      *note += s;
    };
    switch (m8.channels()) {
      case 1:
        *gray8 = m8;
        cv::cvtColor(m8, *bgr8, cv::COLOR_GRAY2BGR);
        append("grayscale input");
        break;
      case 3:
        *bgr8 = m8;
        cv::cvtColor(m8, *gray8, cv::COLOR_BGR2GRAY);
        break;
      case 4:
        cv::cvtColor(m8, *bgr8, cv::COLOR_BGRA2BGR);
        cv::cvtColor(*bgr8, *gray8, cv::COLOR_BGR2GRAY);
        append("dropped alpha channel");
        break;
      default:
        return absl::InvalidArgumentError(
            absl::StrCat("unsupported channel count ", m8.channels()));
    }
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("image conversion failed: ", e.what()));
  }
  return absl::OkStatus();
}

}  // namespace avatar::face

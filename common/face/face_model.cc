// FaceModel loading and the dlib detection / landmark primitives.
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "common/face/face_model_impl.h"
#include "common/face/pose_fit.h"
#include "dlib/opencv/cv_image.h"
#include "opencv2/imgproc.hpp"

namespace avatar::face {

FaceModel::FaceModel() : impl_(std::make_unique<Impl>()) {}
FaceModel::~FaceModel() = default;

absl::StatusOr<std::shared_ptr<const FaceModel>> FaceModel::Load(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat(
        "shape predictor model not found at '", path,
        "' (Debian package libdlib-data installs /usr/share/dlib/shape_predictor_68_face_landmarks.dat)"));
  }
  std::shared_ptr<FaceModel> model(new FaceModel());
  try {
    model->impl_->detector_prototype = dlib::get_frontal_face_detector();
    std::ifstream in(path, std::ios::binary);
    dlib::deserialize(model->impl_->predictor, in);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("'", path, "' is not a dlib shape predictor: ", e.what()));
  }
  if (model->impl_->predictor.num_parts() != kNumLandmarks) {
    return absl::InvalidArgumentError(absl::StrCat("'", path, "' predicts ",
                                                   model->impl_->predictor.num_parts(),
                                                   " landmarks, need the 68-point model"));
  }
  return std::shared_ptr<const FaceModel>(std::move(model));
}

std::vector<Detection> DetectFaces(dlib::frontal_face_detector& detector, const cv::Mat& gray,
                                   const cv::Rect& roi_in, double scale, double threshold) {
  const cv::Rect roi = roi_in & cv::Rect(0, 0, gray.cols, gray.rows);
  std::vector<Detection> out;
  if (roi.width < 8 || roi.height < 8) return out;
  cv::Mat small;
  const cv::Mat region = gray(roi);
  if (std::abs(scale - 1.0) < 1e-3) {
    small = region.isContinuous() ? region : region.clone();
    scale = 1.0;
  } else {
    const cv::Size size(std::max(1, static_cast<int>(std::lround(roi.width * scale))),
                        std::max(1, static_cast<int>(std::lround(roi.height * scale))));
    cv::resize(region, small, size, 0, 0, scale < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  }
  dlib::cv_image<unsigned char> img(small);
  std::vector<dlib::rect_detection> dets;
  detector(img, dets, threshold);
  for (const dlib::rect_detection& d : dets) {
    Detection det;
    det.box = cv::Rect2d(roi.x + d.rect.left() / scale, roi.y + d.rect.top() / scale,
                         (d.rect.width()) / scale, (d.rect.height()) / scale);
    det.score = d.detection_confidence;
    out.push_back(det);
  }
  return out;
}

Landmarks2d PredictLandmarks(const dlib::shape_predictor& predictor, const cv::Mat& gray,
                             const cv::Rect2d& box) {
  dlib::cv_image<unsigned char> img(gray);
  const dlib::rectangle rect(std::lround(box.x), std::lround(box.y),
                             std::lround(box.x + box.width) - 1,
                             std::lround(box.y + box.height) - 1);
  const dlib::full_object_detection shape = predictor(img, rect);
  Landmarks2d out;
  for (int i = 0; i < kNumLandmarks; ++i) out[i] = {double(shape.part(i).x()), double(shape.part(i).y())};
  return out;
}

cv::Rect2d BoxFromLandmarks(const Landmarks2d& landmarks) {
  const Landmarks2d& mean = DlibMeanShapeBox();
  std::vector<Eigen::Vector2d> src(mean.begin(), mean.end()), dst(landmarks.begin(), landmarks.end());
  absl::StatusOr<Similarity2d> image_from_box = FitSimilarity(src, dst);
  if (!image_from_box.ok()) return cv::Rect2d();
  const double side = image_from_box->leftCols<2>().col(0).norm();
  const Eigen::Vector2d centre = Apply(*image_from_box, Eigen::Vector2d(0.5, 0.5));
  return cv::Rect2d(centre.x() - 0.5 * side, centre.y() - 0.5 * side, side, side);
}

}  // namespace avatar::face

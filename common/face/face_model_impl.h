// Private: the dlib objects behind FaceModel, and the detection / landmark primitives the
// analyzer and the tests use. Only .cc files of this library include dlib.
#ifndef AVATAR_COMMON_FACE_FACE_MODEL_IMPL_H_
#define AVATAR_COMMON_FACE_FACE_MODEL_IMPL_H_

#include <vector>

#include "common/face/face_analyzer.h"
#include "dlib/image_processing.h"
#include "dlib/image_processing/frontal_face_detector.h"
#include "opencv2/core.hpp"

namespace avatar::face {

struct FaceModel::Impl {
  dlib::frontal_face_detector detector_prototype;  // copied per analyzer (not const-callable)
  dlib::shape_predictor predictor;
};

struct Detection {
  cv::Rect2d box;  // source pixels
  double score = 0.0;
};

// HOG detection on `gray` (8-bit) restricted to `roi` (source pixels, clipped), resized by
// `scale` first. Boxes come back in source pixels.
std::vector<Detection> DetectFaces(dlib::frontal_face_detector& detector, const cv::Mat& gray,
                                   const cv::Rect& roi, double scale, double threshold);

// 68 landmarks from the shape predictor run in `box` on the full-resolution gray image.
Landmarks2d PredictLandmarks(const dlib::shape_predictor& predictor, const cv::Mat& gray,
                             const cv::Rect2d& box);

// The detector-style box that dlib's mean shape maps onto these landmarks (similarity fit,
// axis-aligned part): what the predictor expects to be given for this face.
cv::Rect2d BoxFromLandmarks(const Landmarks2d& landmarks);

}  // namespace avatar::face

#endif  // AVATAR_COMMON_FACE_FACE_MODEL_IMPL_H_

// Similarity-aligned face crops (64/128/256/384 px) with the transform back to the source
// frame, and the input normalisation every face function relies on (8-bit BGR + gray).
#ifndef AVATAR_COMMON_FACE_ALIGNED_CROP_H_
#define AVATAR_COMMON_FACE_ALIGNED_CROP_H_

#include <string>

#include "absl/status/statusor.h"
#include "common/face/face_template.h"
#include "common/face/pose_fit.h"
#include "opencv2/core.hpp"

namespace avatar::face {

// Crop sizes the pipeline uses (deepfake 64-384 px).
bool IsSupportedCropSize(int size_px);

struct AlignedCrop {
  cv::Mat image;  // size x size, same type as the source (8-bit BGR or gray)
  // Maps crop pixel coordinates to source-image pixel coordinates:
  // x_image = image_from_crop * [x_crop, y_crop, 1]. Pixel centres at integer coordinates.
  Similarity2d image_from_crop = Similarity2d::Zero();
};

// Margin: the template's landmark extent (eyebrows to chin, ear to ear) spans
// 1 / margin_factor of the crop side; 1.5 keeps forehead and the whole jaw.
struct CropOptions {
  int size_px = 256;
  double margin_factor = 1.5;
  absl::Status Validate() const;
};

// Aligns the 13 expression-stable landmarks by a similarity to the frontal template,
// which is placed centred in the crop, so expression does not move the crop.
absl::StatusOr<AlignedCrop> MakeAlignedCrop(const cv::Mat& image, const Landmarks2d& landmarks_image,
                                            const FaceTemplate& face_template,
                                            const CropOptions& options = {});

// Image-pixel landmarks -> the crop's pixels (the inverse of image_from_crop).
Landmarks2d LandmarksInCrop(const Landmarks2d& image_px, const Similarity2d& image_from_crop);

// The eyes and the mouth of one crop (DeepFaceLab's "eyes and mouth priority" region, where
// a face's expression shows): the filled 68-point eye contours (36-41, 42-47) and outer lip
// contour (48-59), grown by grow_iod x the inter-ocular distance (a blink or an open mouth
// stays inside: the lip contour encloses the opening). 8-bit, 255 inside, size_px square;
// landmarks in the crop's pixels. A degenerate input (non-finite points) gives an empty
// (all-zero) mask.
cv::Mat EyesMouthMask(const Landmarks2d& crop_px, int size_px, double grow_iod = 0.15);

// Variance of the Laplacian of an 8-bit gray image: the sharpness score.
double LaplacianVariance(const cv::Mat& gray);

// Input normalisation: any OpenCV image (8/16-bit or float, 1/3/4 channels) to 8-bit BGR
// and 8-bit gray. 16-bit is scaled by 1/257, float assumed in [0, 1]. *note says what was
// converted ("" when nothing was). INVALID_ARGUMENT for empty or unsupported images.
absl::Status NormalizeImage(const cv::Mat& in, cv::Mat* bgr8, cv::Mat* gray8, std::string* note);

}  // namespace avatar::face

#endif  // AVATAR_COMMON_FACE_ALIGNED_CROP_H_

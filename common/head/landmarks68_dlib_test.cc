// Checks the template's 68-point definition against dlib's 68-point detector on a real
// frontal portrait: after a similarity alignment the template's frontal markers must sit close
// to dlib's points, i.e. every index means the same anatomical point in both.
#include <cmath>
#include <string>

#include <Eigen/Geometry>
#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <dlib/opencv.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "common/head/landmarks68.h"
#include "common/head/template_head.h"

namespace avatar::head {
namespace {

// Mean distance after alignment, in units of the outer-eye-corner distance (36-45).
constexpr double kMaxMeanErrorInner = 0.07;  // brows, nose, eyes, lips (17-67)
constexpr double kMaxMeanErrorJaw = 0.12;    // jaw line (0-16): silhouette-dependent
constexpr double kMaxPointError = 0.20;      // any single point
constexpr char kPredictor[] = "/usr/share/dlib/shape_predictor_68_face_landmarks.dat";

TEST(Landmarks68DlibTest, FrontalMarkersMatchDlibOnAPortrait) {
  const std::string image_path = std::string(AVATAR_SOURCE_DIR) + "/tests/data/portraits/obama.jpg";
  cv::Mat bgr = cv::imread(image_path, cv::IMREAD_COLOR);
  ASSERT_FALSE(bgr.empty()) << "missing " << image_path;
  dlib::cv_image<dlib::bgr_pixel> img(bgr);
  dlib::frontal_face_detector detector = dlib::get_frontal_face_detector();
  const std::vector<dlib::rectangle> faces = detector(img);
  ASSERT_EQ(faces.size(), 1u);
  dlib::shape_predictor predictor;
  dlib::deserialize(kPredictor) >> predictor;
  const dlib::full_object_detection shape = predictor(img, faces[0]);
  ASSERT_EQ(shape.num_parts(), 68u);

  auto mesh = LoadTemplateHead();
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  auto tmpl = TemplateFrontal2D(*mesh);
  ASSERT_TRUE(tmpl.ok());
  // Image y points down; the template's y up.
  Eigen::Matrix2Xd src(2, 68), dst(2, 68);
  for (int i = 0; i < 68; ++i) {
    src.col(i) = Eigen::Vector2d((*tmpl)[i].x(), -(*tmpl)[i].y());
    dst.col(i) = Eigen::Vector2d(shape.part(i).x(), shape.part(i).y());
  }
  // Align on the expression-stable points only, then measure every point.
  Eigen::Matrix2Xd s13(2, 13), d13(2, 13);
  for (int k = 0; k < 13; ++k) {
    s13.col(k) = src.col(kPoseLandmarks[k]);
    d13.col(k) = dst.col(kPoseLandmarks[k]);
  }
  const Eigen::Matrix3d T = Eigen::umeyama(s13, d13, true);
  const Eigen::Matrix2Xd aligned = (T.topLeftCorner<2, 2>() * src).colwise() + T.topRightCorner<2, 1>();
  const double iod = (dst.col(45) - dst.col(36)).norm();
  double inner = 0, jaw = 0, worst = 0;
  int worst_i = -1;
  for (int i = 0; i < 68; ++i) {
    const double e = (aligned.col(i) - dst.col(i)).norm() / iod;
    (i <= 16 ? jaw : inner) += e;
    if (e > worst) { worst = e; worst_i = i; }
  }
  inner /= 51;
  jaw /= 17;
  EXPECT_LT(inner, kMaxMeanErrorInner);
  EXPECT_LT(jaw, kMaxMeanErrorJaw);
  EXPECT_LT(worst, kMaxPointError) << "point " << worst_i;
  std::printf("mean error / inter-ocular: inner %.3f, jaw %.3f, worst %.3f (point %d)\n", inner,
              jaw, worst, worst_i);
}

}  // namespace
}  // namespace avatar::head

#include "services/motion/regress_data.h"

#include <cmath>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/deepfake/model.h"
#include "common/deepfake/tiny_model_testing.h"
#include "common/fit/template_rig_test_base.h"
#include "common/head/landmarks68.h"
#include "common/head/template_head.h"
#include "common/motion/random_rig_set.h"
#include "common/render/camera.h"
#include "common/rig/arkit.h"
#include "services/motion/motion_head.h"

namespace avatar {
namespace {

constexpr double kAngleTolDeg = 0.05;
constexpr double kTranslationTolM = 5e-4;

face::Similarity2d Similarity(double scale, double angle_deg, double tx, double ty) {
  const double a = angle_deg * M_PI / 180;
  face::Similarity2d s;
  s << scale * std::cos(a), -scale * std::sin(a), tx, scale * std::sin(a), scale * std::cos(a), ty;
  return s;
}

motion::FrameSolve Pose(double pitch, double yaw, double roll, Eigen::Vector3d t = {0, 0, -0.6}) {
  motion::FrameSolve f;
  f.pitch_deg = pitch;
  f.yaw_deg = yaw;
  f.roll_deg = roll;
  f.translation_m = t;
  return f;
}

TEST(SegmentationEmbeddingsTest, SwapAndInputAppendsTheFirstPassLatent) {
  // A tiny deepfake trained for one step: the passes run for real, their output means nothing.
  auto tiny = deepfake::testing::TrainTinyModel(1);
  ASSERT_TRUE(tiny.ok()) << tiny.status();
  std::unique_ptr<deepfake::DeepfakeModel> model = *std::move(tiny);
  std::vector<cv::Mat> crops;
  for (int i = 0; i < 3; ++i) crops.push_back(cv::Mat(64, 64, CV_8UC3, cv::Scalar(30 * i, 90, 160)));
  auto swap = SegmentationEmbeddings(*model, crops, 2);
  auto both = SegmentationEmbeddings(*model, crops, 2, EmbeddingKind::kSwapAndInput);
  auto first = model->Encode(crops, 2);
  ASSERT_TRUE(swap.ok() && both.ok() && first.ok());
  ASSERT_EQ(swap->cols(), 16);
  ASSERT_EQ(both->cols(), 32);
  ASSERT_EQ(both->rows(), 3);
  EXPECT_LT((both->leftCols(16) - *swap).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_LT((both->rightCols(16) - regress::Embeddings(*first)).cwiseAbs().maxCoeff(), 1e-5);
  // The two passes differ (the swap is not the identity).
  EXPECT_GT((both->leftCols(16) - both->rightCols(16)).cwiseAbs().maxCoeff(), 1e-4);
  auto none = SegmentationEmbeddings(*model, {}, 2, EmbeddingKind::kSwapAndInput);
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(none->cols(), 32);

  // A trained regressor's width names the kind it reads.
  EXPECT_EQ(*EmbeddingKindOf(16, *model), EmbeddingKind::kSwap);
  EXPECT_EQ(*EmbeddingKindOf(32, *model), EmbeddingKind::kSwapAndInput);
  const absl::Status bad = EmbeddingKindOf(512, *model).status();
  EXPECT_EQ(bad.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(bad.message(), ::testing::HasSubstr("512-wide"));
}

// Several streams give each crop the embedding one stream gives it, in the crops' order,
// also when the batches do not divide the crops and there are more streams than batches.
TEST(SegmentationEmbeddingsTest, StreamsKeepEachCropsEmbeddingAndOrder) {
  auto tiny = deepfake::testing::TrainTinyModel(1);
  ASSERT_TRUE(tiny.ok()) << tiny.status();
  std::unique_ptr<deepfake::DeepfakeModel> model = *std::move(tiny);
  std::vector<cv::Mat> crops;
  for (int i = 0; i < 7; ++i) {
    crops.push_back(cv::Mat(64, 64, CV_8UC3, cv::Scalar(30 * i, 200 - 25 * i, 160)));
  }
  auto one = SegmentationEmbeddings(*model, crops, 2, EmbeddingKind::kSwapAndInput, 1);
  ASSERT_TRUE(one.ok()) << one.status();
  for (int streams : {2, 3, 8}) {
    auto many = SegmentationEmbeddings(*model, crops, 2, EmbeddingKind::kSwapAndInput, streams);
    ASSERT_TRUE(many.ok()) << many.status();
    ASSERT_EQ(many->rows(), 7);
    EXPECT_LT((*many - *one).cwiseAbs().maxCoeff(), 1e-5) << streams << " streams";
  }
  // The crops differ, so a row out of place would show.
  EXPECT_GT((one->row(0) - one->row(6)).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_EQ(SegmentationEmbeddings(*model, crops, 2, EmbeddingKind::kSwap, 0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(SegmentationEmbeddings(*model, crops, 0, EmbeddingKind::kSwap, 2).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ChainStreams(3), 3);
  EXPECT_GE(ChainStreams(0), 1);
  EXPECT_EQ(ChainModelThreads(1), 0);
  EXPECT_EQ(ChainModelThreads(2), 1);
}

class CalibratedLandmarksTest : public fit::testing::TemplateRigTest {};
class PredictionToFrameTest : public fit::testing::TemplateRigTest {};

TEST(CropPoseTest, IdentityCropKeepsThePose) {
  const face::Similarity2d identity = Similarity(1, 0, 0, 0);
  double p, y, r;
  CropPose(CameraFromPose(Pose(7, -25, 4)).linear(), identity, &p, &y, &r);
  EXPECT_NEAR(p, 7, 1e-9);
  EXPECT_NEAR(y, -25, 1e-9);
  EXPECT_NEAR(r, 4, 1e-9);
}

TEST(CropPoseTest, ACropTurnedInPlaneTakesOutTheRoll) {
  // A frontal head rolled by 12°: the crop that undoes the image rotation sees no roll.
  const motion::FrameSolve rolled = Pose(0, 0, 12);
  double p, y, r;
  for (double crop_deg : {12.0, -12.0}) {
    CropPose(CameraFromPose(rolled).linear(), Similarity(2.0, crop_deg, 30, 40), &p, &y, &r);
    EXPECT_NEAR(p, 0, 1e-6);
    EXPECT_NEAR(y, 0, 1e-6);
    if (std::abs(r) < 1e-6) return;  // one of the two signs is the undoing one
  }
  ADD_FAILURE() << "neither crop rotation removed the 12° roll (last roll " << r << ")";
}

// The synthetic set's labels rely on its cameras reading back as the sampled angles in the
// performance convention (PoseFromCamera), the same convention the solves use.
TEST(CropPoseTest, SyntheticCamerasReadBackAsTheirSampledPose) {
  auto mesh = head::LoadTemplateHead();
  ASSERT_TRUE(mesh.ok());
  auto rig = rig::BuildArkitRig(*mesh);
  ASSERT_TRUE(rig.ok());
  auto renderer = motion::PosedHeadRenderer::Create(*mesh, *rig, 64, 18, 0.8);
  ASSERT_TRUE(renderer.ok()) << renderer.status();
  motion::RigSample params;
  params.pitch_deg = -8;
  params.yaw_deg = 35;
  params.roll_deg = 5;
  params.weights = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  motion::SegSample out;
  ASSERT_TRUE((*renderer)->Render(params, {}, &out).ok());
  motion::FrameSolve got;
  PoseFromCamera(out.camera.cam_from_world, &got);
  EXPECT_NEAR(got.pitch_deg, params.pitch_deg, 1e-3);
  EXPECT_NEAR(got.yaw_deg, params.yaw_deg, 1e-3);
  EXPECT_NEAR(got.roll_deg, params.roll_deg, 1e-3);
}

// The prediction a perfect regressor makes for a head at `truth` with weights `w`: the
// rig's markers (moved by `offsets`) projected into a 640x480 frame and read in the crop, and
// the pose as the crop camera sees it (relative to the ray to the head).
regress::Prediction ExactPrediction(const rig::Rig& rig, const Eigen::VectorXf& w,
                                    const motion::FrameSolve& truth,
                                    const fit::MarkerOffsets68& offsets,
                                    const face::Similarity2d& image_from_crop, int crop_px,
                                    double fov_deg) {
  Eigen::Matrix3Xf posed;
  EXPECT_TRUE(rig::EvaluateRig(rig, w, &posed).ok());
  const Eigen::Isometry3d cam_from_head = CameraFromPose(truth);
  const render::Camera cam = render::Camera::FromFov(640, 480, fov_deg, cam_from_head);
  std::array<Eigen::Vector2d, regress::kNumLandmarks> px;
  const auto& frontal = head::FrontalLandmarks68();
  for (int k = 0; k < regress::kNumLandmarks; ++k) {
    Eigen::Vector3d x = Eigen::Vector3d::Zero();
    for (int j = 0; j < 3; ++j) x += frontal[k].weight[j] * posed.col(frontal[k].vertex[j]).cast<double>();
    px[k] = cam.ProjectCam(cam_from_head * (x + offsets[k]));
  }
  regress::Prediction pred;
  pred.weights = w;
  pred.landmarks = CropLandmarks(px, image_from_crop, crop_px);
  const Eigen::Matrix3d ray =
      Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), cam_from_head.translation().normalized())
          .toRotationMatrix();
  CropPose(ray.transpose() * cam_from_head.linear(), image_from_crop, &pred.pitch_deg, &pred.yaw_deg,
           &pred.roll_deg);
  return pred;
}

TEST_F(PredictionToFrameTest, RecoversPoseAndTranslationFromExactLandmarks) {
  constexpr double kFov = 40;
  constexpr int kW = 640, kH = 480;
  auto placer = PredictionToFrame::Create(*mesh_, *rig_, kFov);
  ASSERT_TRUE(placer.ok()) << placer.status();

  Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  w[rig::kJawOpen] = 0.3f;
  w[rig::kMouthSmileLeft] = 0.5f;
  // Off the optical axis, so the ray correction matters.
  const motion::FrameSolve truth = Pose(6, 22, -3, {0.07, -0.04, -0.55});
  const face::Similarity2d image_from_crop = Similarity(1.7, 8, 210, 90);
  constexpr int kCropPx = 128;
  const regress::Prediction pred = ExactPrediction(*rig_, w, truth, fit::ZeroMarkerOffsets(),
                                                   image_from_crop, kCropPx, kFov);

  motion::FrameSolve got;
  ASSERT_TRUE(placer->Convert(pred, image_from_crop, kCropPx, kW, kH, &got).ok());
  EXPECT_TRUE(got.face_found);
  EXPECT_NEAR(got.pitch_deg, truth.pitch_deg, kAngleTolDeg);
  EXPECT_NEAR(got.yaw_deg, truth.yaw_deg, kAngleTolDeg);
  EXPECT_NEAR(got.roll_deg, truth.roll_deg, kAngleTolDeg);
  EXPECT_LT((got.translation_m - truth.translation_m).norm(), kTranslationTolM);
  EXPECT_NEAR(got.weights[rig::kJawOpen], 0.3f, 1e-6);
}

// A rendered synthetic sample as the regress stage reads it back from its dataset.
motion::SegSampleInfo RenderedSample(const head::HeadMesh& mesh, const rig::Rig& rig,
                                     float jaw_open) {
  auto renderer = motion::PosedHeadRenderer::Create(mesh, rig, 128, 18, 0.8);
  EXPECT_TRUE(renderer.ok()) << renderer.status();
  motion::RigSample params;
  params.pitch_deg = 5;
  params.yaw_deg = -20;
  params.roll_deg = 3;
  params.weights = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  params.weights[rig::kJawOpen] = jaw_open;
  motion::SegSample out;
  EXPECT_TRUE((*renderer)->Render(params, {}, &out).ok());
  motion::SegSampleInfo info;
  info.params = params;
  info.camera = out.camera;
  info.landmarks_head = out.landmarks_head;
  info.landmarks = out.landmarks;
  return info;
}

// A calibration that moves every marker 4 mm along the head frame's -y, and the chin and lower
// lip 6 mm more per unit of jawOpen.
fit::MarkerCalibration TestCalibration() {
  fit::MarkerCalibration c;
  for (int k = 0; k < head::kNumLandmarks68; ++k) {
    c.constant[k] = Eigen::Vector3d(0, -0.004, 0);
    if (k == 8 || (k >= 56 && k <= 58)) c.per_jaw_open[k] = Eigen::Vector3d(0, -0.006, 0.001);
  }
  return c;
}

TEST_F(CalibratedLandmarksTest, ZeroCalibrationReproducesTheRenderersProjection) {
  const motion::SegSampleInfo s = RenderedSample(*mesh_, *rig_, 0.4f);
  ASSERT_EQ(s.landmarks.size(), 68u);
  ASSERT_EQ(s.landmarks_head.size(), 68u);
  // Recomputed from the head-frame points with a zero offset through the camera: the same
  // pixels the renderer projected (so a calibrated label differs by the offsets alone).
  fit::MarkerCalibration tiny;
  tiny.constant[0] = Eigen::Vector3d(1e-12, 0, 0);  // not IsZero(): takes the projection path
  const face::Landmarks2d recomputed = CalibratedLandmarks(s, tiny);
  for (int k = 0; k < 68; ++k) {
    EXPECT_LT((recomputed[k] - s.landmarks[k].pixel.cast<double>()).norm(), 1e-3) << k;
  }
  const face::Landmarks2d plain = CalibratedLandmarks(s, fit::MarkerCalibration());
  for (int k = 0; k < 68; ++k) EXPECT_EQ(plain[k], s.landmarks[k].pixel.cast<double>()) << k;
}

TEST_F(CalibratedLandmarksTest, OffsetsFollowTheSamplesJawOpen) {
  const fit::MarkerCalibration c = TestCalibration();
  for (float jaw : {0.0f, 0.8f}) {
    SCOPED_TRACE(jaw);
    const motion::SegSampleInfo s = RenderedSample(*mesh_, *rig_, jaw);
    const face::Landmarks2d got = CalibratedLandmarks(s, c);
    const fit::MarkerOffsets68 offsets = c.OffsetsAt(jaw);
    for (int k = 0; k < 68; ++k) {
      const Eigen::Vector3d x =
          s.camera.cam_from_world * (s.landmarks_head[k].cast<double>() + offsets[k]);
      EXPECT_LT((got[k] - s.camera.ProjectCam(x)).norm(), 1e-9) << k;
    }
    // The chin moves further than the brow when the jaw is open, not when it is closed.
    const double chin = (got[8] - s.landmarks[8].pixel.cast<double>()).norm();
    const double brow = (got[19] - s.landmarks[19].pixel.cast<double>()).norm();
    EXPECT_GT(brow, 0.1);
    if (jaw > 0) {
      EXPECT_GT(chin, 1.5 * brow);
    } else {
      EXPECT_NEAR(chin, brow, 0.5 * brow);
    }
  }
}

// Predicted landmarks in the calibrated definition are placed against the calibrated markers:
// the pose comes back exactly with the calibration and is off without it.
TEST_F(PredictionToFrameTest, PlacesCalibratedLandmarksAgainstCalibratedMarkers) {
  constexpr double kFov = 40;
  constexpr int kW = 640, kH = 480;
  const fit::MarkerCalibration c = TestCalibration();
  Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  w[rig::kJawOpen] = 0.5f;
  const motion::FrameSolve truth = Pose(4, -15, 2, {0.03, 0.02, -0.6});
  const face::Similarity2d image_from_crop = Similarity(1.5, -5, 180, 70);
  constexpr int kCropPx = 128;
  const regress::Prediction pred =
      ExactPrediction(*rig_, w, truth, c.OffsetsAt(0.5), image_from_crop, kCropPx, kFov);

  auto calibrated = PredictionToFrame::Create(*mesh_, *rig_, kFov, c);
  auto plain = PredictionToFrame::Create(*mesh_, *rig_, kFov);
  ASSERT_TRUE(calibrated.ok() && plain.ok());
  motion::FrameSolve got, got_plain;
  ASSERT_TRUE(calibrated->Convert(pred, image_from_crop, kCropPx, kW, kH, &got).ok());
  ASSERT_TRUE(plain->Convert(pred, image_from_crop, kCropPx, kW, kH, &got_plain).ok());
  EXPECT_NEAR(got.pitch_deg, truth.pitch_deg, kAngleTolDeg);
  EXPECT_NEAR(got.yaw_deg, truth.yaw_deg, kAngleTolDeg);
  EXPECT_LT((got.translation_m - truth.translation_m).norm(), kTranslationTolM);
  EXPECT_GT((got_plain.translation_m - truth.translation_m).norm(), 2 * kTranslationTolM);
}

TEST_F(PredictionToFrameTest, RejectsBadInput) {
  auto bad_fov = PredictionToFrame::Create(*mesh_, *rig_, 0);
  EXPECT_EQ(bad_fov.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad_fov.status().message().find("fov_x_deg"), std::string::npos);
  auto placer = PredictionToFrame::Create(*mesh_, *rig_, 40);
  ASSERT_TRUE(placer.ok());
  regress::Prediction pred;
  pred.weights = Eigen::VectorXf::Zero(5);
  pred.landmarks.setConstant(0.5f);
  motion::FrameSolve out;
  absl::Status st = placer->Convert(pred, Similarity(1, 0, 0, 0), 128, 640, 480, &out);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("5 weights"), std::string::npos) << st;
}

}  // namespace
}  // namespace avatar

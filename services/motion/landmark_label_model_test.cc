#include "services/motion/landmark_label_model.h"

#include <cmath>
#include <optional>

#include <gtest/gtest.h>

#include "common/fit/template_rig_test_base.h"
#include "common/rig/arkit.h"
#include "services/motion/head_calibration.h"
#include "services/motion/motion_head.h"
#include "services/motion/regress_data.h"

namespace avatar {
namespace {

render::Texture FlatTexture(float r, float g, float b) {
  render::Texture t;
  t.width = t.height = 64;
  t.rgb.resize(64 * 64 * 3);
  for (size_t i = 0; i < t.rgb.size(); i += 3) {
    t.rgb[i] = r;
    t.rgb[i + 1] = g;
    t.rgb[i + 2] = b;
  }
  return t;
}

class LandmarkLabelModelTest : public fit::testing::TemplateRigTest {
 protected:
  // The detector's error per landmark (fraction of the inter-ocular distance), as a marker
  // calibration measures it; the default input_noise puts half of it on the inputs.
  const std::vector<double> noise_ = std::vector<double>(head::kNumLandmarks68, 0.03);
  // Small frames keep the renders and dlib cheap; the face is still ~40 px between the eyes.
  LabelModelView view_ = [] {
    LabelModelView v;
    v.width = 320;
    v.height = 240;
    return v;
  }();
};

// A flat skin-coloured head: dlib finds the face in the shading of the geometry, and the
// jaw line and lips move with the rig. The model, trained on 300 renders, reads the jaw of
// 80 renders drawn with another seed far better than their mean does.
TEST_F(LandmarkLabelModelTest, ReadsTheJawOfRendersItHasNotSeen) {
  const render::Texture skin = FlatTexture(0.8f, 0.62f, 0.52f);
  LandmarkLabelModelOptions o;
  o.renders = 300;
  o.steps = 800;
  o.ensemble = 2;  // the averaging path too
  o.threads = 1;   // ctest runs two tests at once on 2 cores
  LandmarkLabelModelReport rep;
  std::vector<std::string> progress;
  auto model = LandmarkLabelModel::Train(*mesh_, *rig_, skin, view_, noise_, o, nullptr,
                                         [&](const std::string& m) { progress.push_back(m); },
                                         &rep);
  ASSERT_TRUE(model.ok()) << model.status();
  std::cout << "renders " << rep.render_seconds << " s, training " << rep.training_seconds
            << " s\n";
  EXPECT_EQ(rep.renders, 300);
  EXPECT_GE(rep.detected, 200);
  ASSERT_EQ(progress.size(), 5u);  // renders 100, 200, 300; then each model
  EXPECT_EQ(progress[2], "label model: 300 of 300 renders detected");
  EXPECT_EQ(progress[4], "label model: 2 of 2 models trained");
  EXPECT_NEAR(rep.distance_m, 0.6, 1e-9);  // no face size given

  auto test = RandomKnownFrames(80, 4242, o.yaw_max_deg, o.jaw_open_fraction);
  ASSERT_TRUE(test.ok()) << test.status();
  auto detector = TexturedHeadDetector::Create(*mesh_, skin);
  ASSERT_TRUE(detector.ok()) << detector.status();
  double model_mae = 0, mean_mae = 0, truth_mean = 0;
  std::vector<std::pair<double, double>> pairs;  // truth, model
  Eigen::Matrix3Xf positions;
  for (const motion::FrameSolve& f : *test) {
    Eigen::VectorXf w(motion::kNumWeights);
    for (int k = 0; k < motion::kNumWeights; ++k) w[k] = f.weights[k];
    ASSERT_TRUE(rig::EvaluateRig(*rig_, w, &positions).ok());
    auto d = (*detector)->Detect(positions, render::Camera::FromFov(view_.width, view_.height,
                                                                     view_.fov_x_deg,
                                                                     CameraFromPose(f)));
    ASSERT_TRUE(d.ok()) << d.status();
    if (!d->has_value()) continue;
    auto got = (*model)->Weights(CropLandmarks((*d)->landmarks, (*d)->image_from_crop, 64));
    ASSERT_TRUE(got.ok()) << got.status();
    ASSERT_EQ(got->size(), motion::kNumWeights);
    EXPECT_GE(got->minCoeff(), 0.f);
    EXPECT_LE(got->maxCoeff(), 1.f);
    pairs.emplace_back(w[rig::kJawOpen], (*got)[rig::kJawOpen]);
    truth_mean += w[rig::kJawOpen];
  }
  ASSERT_GE(pairs.size(), 60u);
  truth_mean /= pairs.size();
  for (const auto& [t, m] : pairs) {
    model_mae += std::abs(m - t) / pairs.size();
    mean_mae += std::abs(truth_mean - t) / pairs.size();
  }
  std::cout << "jawOpen MAE on unseen renders: model " << model_mae << ", their mean "
            << mean_mae << " (" << pairs.size() << " detected)\n";
  EXPECT_LT(model_mae, 0.5 * mean_mae);

  // Bad landmarks are refused, not read.
  regress::NormalizedLandmarks bad = regress::NormalizedLandmarks::Zero();
  bad(5, 0) = std::nanf("");
  EXPECT_EQ((*model)->Weights(bad).status().code(), absl::StatusCode::kInvalidArgument);
}

// The ensemble's models train in parallel with two threads (one torch thread each): the same
// models as one after the other on one thread, so a job's labels do not depend on it.
TEST_F(LandmarkLabelModelTest, ParallelTrainingGivesTheSameModels) {
  const render::Texture skin = FlatTexture(0.8f, 0.62f, 0.52f);
  LandmarkLabelModelOptions o;
  o.renders = 120;
  o.steps = 150;
  o.ensemble = 2;
  o.threads = 1;
  auto serial = LandmarkLabelModel::Train(*mesh_, *rig_, skin, view_, noise_, o);
  ASSERT_TRUE(serial.ok()) << serial.status();
  o.threads = 2;
  auto parallel = LandmarkLabelModel::Train(*mesh_, *rig_, skin, view_, noise_, o);
  ASSERT_TRUE(parallel.ok()) << parallel.status();
  o.seed += 10;  // a different model, to show the comparison can tell models apart
  auto other = LandmarkLabelModel::Train(*mesh_, *rig_, skin, view_, noise_, o);
  ASSERT_TRUE(other.ok()) << other.status();

  regress::NormalizedLandmarks m = regress::NormalizedLandmarks::Zero();
  for (int i = 0; i < m.rows(); ++i) m.row(i) << 0.3f + 0.005f * i, 0.2f + 0.008f * (i % 17);
  auto a = (*serial)->Weights(m), b = (*parallel)->Weights(m), c = (*other)->Weights(m);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_EQ((*a - *b).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_GT((*a - *c).cwiseAbs().maxCoeff(), 1e-4f);
}

// A black head shows no face: FAILED_PRECONDITION with the count, nothing trained.
TEST_F(LandmarkLabelModelTest, AHeadWithoutAFaceFailsWithTheCount) {
  LandmarkLabelModelOptions o;
  o.renders = 100;
  LandmarkLabelModelReport rep;
  auto model = LandmarkLabelModel::Train(*mesh_, *rig_, FlatTexture(0, 0, 0), view_, noise_, o,
                                         nullptr, nullptr, &rep);
  EXPECT_EQ(model.status().code(), absl::StatusCode::kFailedPrecondition) << model.status();
  EXPECT_NE(model.status().message().find("found the face in only 0 of 100"), std::string::npos)
      << model.status();
  EXPECT_EQ(rep.detected, 0);
}

TEST_F(LandmarkLabelModelTest, RejectsBadInputAndStopsWhenCancelled) {
  const render::Texture skin = FlatTexture(0.8f, 0.62f, 0.52f);
  LandmarkLabelModelOptions o;
  o.renders = 10;  // < 100
  EXPECT_EQ(LandmarkLabelModel::Train(*mesh_, *rig_, skin, view_, noise_, o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o = {};
  o.yaw_max_deg = 90;
  EXPECT_EQ(o.Validate().message(), "LandmarkLabelModelOptions.yaw_max_deg must be in (0, 80]");
  o = {};
  o.ensemble = 0;
  EXPECT_EQ(LandmarkLabelModel::Train(*mesh_, *rig_, skin, view_, noise_, o).status().code(),
            absl::StatusCode::kInvalidArgument);
  // Input noise needs the detector's 68 errors.
  auto no_noise = LandmarkLabelModel::Train(*mesh_, *rig_, skin, view_, {}, {});
  EXPECT_EQ(no_noise.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(no_noise.status().message().find("detector's error"), std::string::npos)
      << no_noise.status();
  LabelModelView tiny;
  tiny.width = 10;
  EXPECT_EQ(LandmarkLabelModel::Train(*mesh_, *rig_, skin, tiny, noise_, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(LandmarkLabelModel::Train(*mesh_, *rig_, render::Texture(), view_, noise_, {})
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  CancelToken cancel;
  cancel.Cancel();
  EXPECT_EQ(LandmarkLabelModel::Train(*mesh_, *rig_, skin, view_, noise_, {}, &cancel).status().code(),
            absl::StatusCode::kCancelled);
}

}  // namespace
}  // namespace avatar

#include "services/motion/landmark_label_model.h"

#include <cmath>
#include <optional>

#include <gtest/gtest.h>

#include "common/fit/template_rig_test_base.h"
#include "common/motion/performance.h"
#include "common/rig/arkit.h"
#include "common/util/status_macros.h"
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

  // dlib on a render of the head at frame f's pose and weights (nullopt: no face found).
  absl::StatusOr<std::optional<TexturedHeadDetector::Detection>> DetectFrame(
      TexturedHeadDetector& detector, const motion::FrameSolve& f, Eigen::VectorXf* weights) {
    weights->resize(motion::kNumWeights);
    for (int k = 0; k < motion::kNumWeights; ++k) (*weights)[k] = f.weights[k];
    Eigen::Matrix3Xf positions;
    RETURN_IF_ERROR(rig::EvaluateRig(*rig_, *weights, &positions));
    return detector.Detect(positions, render::Camera::FromFov(view_.width, view_.height,
                                                              view_.fov_x_deg, CameraFromPose(f)));
  }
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
  for (const motion::FrameSolve& f : *test) {
    Eigen::VectorXf w;
    auto d = DetectFrame(**detector, f, &w);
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

// The stored model (the regress stage keeps it for the solve stage when the regressor reads
// its weights) reads as the trained one did, one frame or many at once; bytes that are not
// a label model, or are cut short, are INVALID_ARGUMENT.
TEST_F(LandmarkLabelModelTest, BytesRoundTripAndBatchesReadTheSame) {
  const render::Texture skin = FlatTexture(0.8f, 0.62f, 0.52f);
  LandmarkLabelModelOptions o;
  o.renders = 120;
  o.steps = 100;
  o.ensemble = 2;
  auto model = LandmarkLabelModel::Train(*mesh_, *rig_, skin, view_, noise_, o);
  ASSERT_TRUE(model.ok()) << model.status();
  absl::StatusOr<std::string> bytes = (*model)->ToBytes();
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  auto loaded = LandmarkLabelModel::FromBytes(*bytes);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  // dlib's landmarks on renders at known expressions.
  auto known = RandomKnownFrames(12, 99, o.yaw_max_deg, o.jaw_open_fraction);
  ASSERT_TRUE(known.ok()) << known.status();
  auto detector = TexturedHeadDetector::Create(*mesh_, skin);
  ASSERT_TRUE(detector.ok()) << detector.status();
  std::vector<regress::NormalizedLandmarks> frames;
  for (const motion::FrameSolve& f : *known) {
    Eigen::VectorXf w;
    auto d = DetectFrame(**detector, f, &w);
    ASSERT_TRUE(d.ok()) << d.status();  // (a missed face is ok(nullopt))
    if (d->has_value()) {
      frames.push_back(CropLandmarks((*d)->landmarks, (*d)->image_from_crop, 64));
    }
  }
  ASSERT_GE(frames.size(), 3u);
  const int n = static_cast<int>(frames.size());
  absl::StatusOr<Eigen::MatrixXf> batch = (*loaded)->Weights(frames);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(batch->rows(), n);
  ASSERT_EQ(batch->cols(), motion::kNumWeights);
  double spread = 0;
  for (int f = 0; f < n; ++f) {
    absl::StatusOr<Eigen::VectorXf> one = (*model)->Weights(frames[f]);
    ASSERT_TRUE(one.ok());
    EXPECT_LT((batch->row(f).transpose() - *one).cwiseAbs().maxCoeff(), 1e-6f) << f;
    spread += (batch->row(f) - batch->row(0)).cwiseAbs().sum();
  }
  EXPECT_GT(spread, 0);  // the frames are read apart: the comparison can fail
  // Appended as columns after a regressor's rows.
  frames.resize(3);
  *batch = Eigen::MatrixXf(batch->topRows(3));
  regress::Embeddings rows = regress::Embeddings::Constant(3, 4, 7.f);
  absl::StatusOr<regress::Embeddings> with = WithLabelModelWeights(**loaded, rows, frames);
  ASSERT_TRUE(with.ok()) << with.status();
  EXPECT_EQ(with->cols(), 4 + motion::kNumWeights);
  EXPECT_EQ(with->leftCols(4), rows);
  EXPECT_LT((Eigen::MatrixXf(with->rightCols(motion::kNumWeights)) - *batch).cwiseAbs().maxCoeff(),
            1e-6f);
  EXPECT_EQ(WithLabelModelWeights(**loaded, rows, {frames[0]}).status().code(),
            absl::StatusCode::kInvalidArgument);
  for (const std::string& junk :
       {std::string("not a model"), bytes->substr(0, bytes->size() / 2), *bytes + "x"}) {
    auto bad = LandmarkLabelModel::FromBytes(junk);
    EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument) << junk.size();
  }
}

// A regressor briefly trained on 16 random rows: of the landmarks alone (embedding_cols 0, a
// label model's member) or of an embedding too.
std::unique_ptr<regress::Regressor> TinyRegressor(uint64_t seed, int embedding_cols) {
  std::vector<regress::SyntheticExample> syn(16);
  for (size_t i = 0; i < syn.size(); ++i) {
    syn[i].weights = Eigen::VectorXf::Constant(motion::kNumWeights, 0.05f * static_cast<float>(i));
    syn[i].landmarks = (regress::NormalizedLandmarks::Random().array() + 1) / 2;
  }
  regress::RegressorOptions o;
  o.landmark_inputs = true;
  o.stage1_steps = 20;
  o.stage2_steps = 1;
  o.stage3_steps = 0;
  o.num_threads = 1;
  o.seed = seed;
  auto r = regress::Regressor::Train(regress::Embeddings::Random(16, embedding_cols), syn,
                                     regress::Embeddings(0, embedding_cols), {}, o);
  return r.ok() ? *std::move(r) : nullptr;
}

// A label model of given members (what a bench builds without renders) averages their
// weights; no member, or one that reads an embedding, is INVALID_ARGUMENT.
TEST(LandmarkLabelModelMembersTest, AveragesItsMembersAndRefusesOthers) {
  std::vector<std::unique_ptr<regress::Regressor>> members;
  for (uint64_t seed : {1, 2}) {
    members.push_back(TinyRegressor(seed, 0));
    ASSERT_NE(members.back(), nullptr);
  }
  std::vector<regress::NormalizedLandmarks> probe(3);
  for (regress::NormalizedLandmarks& l : probe) {
    l = (regress::NormalizedLandmarks::Random().array() + 1) / 2;
  }
  Eigen::MatrixXf mean = Eigen::MatrixXf::Zero(3, motion::kNumWeights);
  std::vector<Eigen::VectorXf> first;
  for (const std::unique_ptr<regress::Regressor>& m : members) {
    auto p = m->Predict(regress::Embeddings(3, 0), probe, regress::Regressor::Domain::kSynthetic);
    ASSERT_TRUE(p.ok()) << p.status();
    for (int i = 0; i < 3; ++i) {
      mean.row(i) += 0.5f * (*p)[i].weights.transpose();
      if (first.size() < 3) first.push_back((*p)[i].weights);
    }
  }
  // The members read apart, so the mean is not either one's answer.
  EXPECT_GT((mean.row(0).transpose() - first[0]).cwiseAbs().maxCoeff(), 1e-4f);
  auto model = LandmarkLabelModel::FromMembers(std::move(members));
  ASSERT_TRUE(model.ok()) << model.status();
  absl::StatusOr<Eigen::MatrixXf> w = (*model)->Weights(probe);
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_LT((*w - mean).cwiseAbs().maxCoeff(), 1e-6f);

  EXPECT_EQ(LandmarkLabelModel::FromMembers({}).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::vector<std::unique_ptr<regress::Regressor>> reads_embedding;
  reads_embedding.push_back(TinyRegressor(1, 4));
  ASSERT_NE(reads_embedding.back(), nullptr);
  auto refused = LandmarkLabelModel::FromMembers(std::move(reads_embedding));
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(refused.status().message(), "member 0 does not read the landmarks alone");
}

// The solve stage's blend moves each frame's 52 weights the given fraction toward the label
// model's (the last 52 columns of its row); the columns before them are not read. A fraction
// outside [0, 1] or a count that does not match is INVALID_ARGUMENT, nothing changed.
TEST(LandmarkLabelModelBlendTest, MovesTheWeightsTowardTheAppendedColumns) {
  regress::Embeddings rows = regress::Embeddings::Constant(2, 3 + motion::kNumWeights, 7.f);
  rows.rightCols(motion::kNumWeights).row(0).setConstant(1.f);
  rows.rightCols(motion::kNumWeights).row(1).setConstant(0.5f);
  rows(1, rows.cols() - 1) = 0.f;
  std::vector<regress::Prediction> p(2);
  p[0].weights = Eigen::VectorXf::Constant(motion::kNumWeights, 0.2f);
  p[1].weights = Eigen::VectorXf::Constant(motion::kNumWeights, 0.9f);
  ASSERT_TRUE(BlendWithLabelModelWeights(rows, 0.25, &p).ok());
  EXPECT_NEAR(p[0].weights[0], 0.75 * 0.2 + 0.25 * 1.0, 1e-6);
  EXPECT_NEAR(p[1].weights[0], 0.75 * 0.9 + 0.25 * 0.5, 1e-6);
  EXPECT_NEAR(p[1].weights[motion::kNumWeights - 1], 0.75 * 0.9, 1e-6);
  const std::vector<regress::Prediction> before = p;
  for (double bad : {-0.1, 1.5, std::nan("")}) {
    EXPECT_EQ(BlendWithLabelModelWeights(rows, bad, &p).code(), absl::StatusCode::kInvalidArgument);
  }
  EXPECT_EQ(BlendWithLabelModelWeights(regress::Embeddings(rows.topRows(1)), 0.5, &p).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(BlendWithLabelModelWeights(regress::Embeddings(rows.leftCols(3)), 0.5, &p).code(),
            absl::StatusCode::kInvalidArgument);
  std::vector<regress::Prediction> short_second = p;
  short_second[1].weights.resize(3);
  EXPECT_EQ(BlendWithLabelModelWeights(rows, 0.5, &short_second).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(short_second[0].weights, before[0].weights);
  for (int i = 0; i < 2; ++i) EXPECT_EQ(p[i].weights, before[i].weights);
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

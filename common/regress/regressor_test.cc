// Regressor tests: learnability on the toy problem (toy_problem.h), the effect of stage 3 on
// out-of-range yaw, serialisation, determinism, thread safety and input checks.
#include "common/regress/regressor.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <random>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "common/regress/toy_problem.h"

namespace avatar::regress {
namespace {

using ::testing::HasSubstr;

// Held-out errors on the toy problem, measured over 4 regressor/problem seeds (ranges in the
// comments, README.md "Numbers"), with ~1.4x margin.
constexpr double kMaxPoseMaeDeg = 4.5;      // measured 2.79 - 2.99 deg (mean of the 3 angles)
constexpr double kMaxJawMae = 0.065;        // measured 0.035 - 0.041
constexpr double kMaxWeightRmse = 0.13;     // measured 0.084 - 0.089 (the 48 non-jaw controls)
constexpr double kMaxLandmarkError = 0.05;  // measured 0.033 - 0.035 (mean Euclidean, [0,1])
// The trained model must beat predicting the training mean by these factors (measured:
// pose 5.3 - 5.8x, jaw 5.05 - 5.35x, weights 2.92 - 3.10x, landmarks 2.87 - 3.0x).
constexpr double kMinPoseJawGainOverMean = 3.0;
constexpr double kMinWeightLandmarkGainOverMean = 2.0;

// weight_output_margin 0.1 against the plain sigmoid (RegressorOutputMarginTest): rest
// weights' MAE at most this fraction, at least this fraction of them exactly 0, the active
// weights' MAE at most this factor.
// Measured: rest MAE 0.0233 against 0.0260 (0.90x), 50 % exactly 0 (plain: none), active MAE
// 0.100 against 0.118 (0.85x).
constexpr double kRestGain = 0.95, kMinExactZero = 0.3, kActiveSlack = 0.95;

struct Metrics {
  double pose_mae_deg = 0, yaw_mae_deg = 0, jaw_mae = 0, weight_rmse = 0, landmark_error = 0;
};

std::ostream& operator<<(std::ostream& os, const Metrics& m) {
  return os << "pose MAE " << m.pose_mae_deg << " deg, yaw MAE " << m.yaw_mae_deg
            << " deg, jaw MAE " << m.jaw_mae << ", weight RMSE " << m.weight_rmse
            << ", landmark error " << m.landmark_error;
}

bool IsJaw(int c) {
  for (int j : JawControls()) {
    if (j == c) return true;
  }
  return false;
}

Metrics Evaluate(const std::vector<Prediction>& pred, const std::vector<SyntheticExample>& truth) {
  Metrics m;
  const double n = static_cast<double>(truth.size());
  for (size_t i = 0; i < truth.size(); ++i) {
    const Prediction& p = pred[i];
    const SyntheticExample& t = truth[i];
    m.pose_mae_deg += (std::abs(p.pitch_deg - t.pitch_deg) + std::abs(p.yaw_deg - t.yaw_deg) +
                       std::abs(p.roll_deg - t.roll_deg)) /
                      3 / n;
    m.yaw_mae_deg += std::abs(p.yaw_deg - t.yaw_deg) / n;
    for (int c = 0; c < kNumControls; ++c) {
      const double d = p.weights[c] - t.weights[c];
      if (IsJaw(c)) {
        m.jaw_mae += std::abs(d) / (4 * n);
      } else {
        m.weight_rmse += d * d / (48 * n);
      }
    }
    m.landmark_error += (p.landmarks - t.landmarks).rowwise().norm().mean() / n;
  }
  m.weight_rmse = std::sqrt(m.weight_rmse);
  return m;
}

// The trivial predictor: the training set's mean pose, weights and landmarks for everyone.
std::vector<Prediction> MeanPredictor(const std::vector<SyntheticExample>& train, size_t n) {
  Prediction mean;
  mean.weights = Eigen::VectorXf::Zero(kNumControls);
  mean.landmarks.setZero();
  for (const SyntheticExample& t : train) {
    mean.pitch_deg += t.pitch_deg / train.size();
    mean.yaw_deg += t.yaw_deg / train.size();
    mean.roll_deg += t.roll_deg / train.size();
    mean.weights += t.weights / static_cast<float>(train.size());
    mean.landmarks += t.landmarks / static_cast<float>(train.size());
  }
  return std::vector<Prediction>(n, mean);
}

std::vector<RealExample> AsReal(const std::vector<SyntheticExample>& s) {
  std::vector<RealExample> r(s.size());
  for (size_t i = 0; i < s.size(); ++i) r[i].landmarks = s[i].landmarks;
  return r;
}

RegressorOptions SmallOptions() {
  RegressorOptions o;
  o.pose_hidden = {128, 64};
  o.jaw_hidden = {64, 64};
  o.expression_hidden = {128, 128};
  o.landmark_hidden = {128, 128};
  o.stage1_steps = 1500;
  o.stage2_steps = 1000;
  o.stage3_steps = 300;
  o.batch_size = 64;
  o.num_threads = 1;
  return o;
}

// A synthetic training set (1500), a real set (real_count; its truth for labels) and a test
// set (300) from one toy problem, in that order.
struct ToySets {
  Embeddings syn_e, real_e, test_e;
  std::vector<SyntheticExample> syn, real_truth, test;
};
ToySets DrawToySets(int real_count) {
  toy::ToyProblem problem;
  ToySets s;
  problem.Draw(1500, toy::Sampling(), &s.syn_e, &s.syn);
  problem.Draw(real_count, toy::Sampling(), &s.real_e, &s.real_truth);
  problem.Draw(300, toy::Sampling(), &s.test_e, &s.test);
  return s;
}

// One trained model shared by the tests that only need "a trained regressor".
class RegressorTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    toy::ToyProblem problem;
    problem.Draw(1500, toy::Sampling(), &train_e_, &train_);
    problem.Draw(300, toy::Sampling(), &test_e_, &test_);
    absl::StatusOr<std::unique_ptr<Regressor>> r =
        Regressor::Train(train_e_, train_, Embeddings(), {}, SmallOptions());
    ASSERT_TRUE(r.ok()) << r.status();
    model_ = r->release();
  }
  static void TearDownTestSuite() { delete model_; }

  static Embeddings train_e_, test_e_;
  static std::vector<SyntheticExample> train_, test_;
  static Regressor* model_;
};
Embeddings RegressorTest::train_e_, RegressorTest::test_e_;
std::vector<SyntheticExample> RegressorTest::train_, RegressorTest::test_;
Regressor* RegressorTest::model_ = nullptr;

TEST_F(RegressorTest, LearnsTheToyProblem) {
  ASSERT_NE(model_, nullptr);
  absl::StatusOr<std::vector<Prediction>> pred = model_->Predict(test_e_);
  ASSERT_TRUE(pred.ok()) << pred.status();
  ASSERT_EQ(pred->size(), test_.size());
  const Metrics m = Evaluate(*pred, test_);
  const Metrics base = Evaluate(MeanPredictor(train_, test_.size()), test_);
  std::cout << "held-out model: " << m << "\nheld-out mean predictor: " << base << "\n";
  const TrainingReport& r = model_->report();
  std::cout << "report: stage1 pose " << r.stage1_pose << " jaw " << r.stage1_jaw << " expr "
            << r.stage1_expression << " stage2 hinge " << r.stage2_landmark_hinge
            << " stage3 pose " << r.stage3_pose << " syn hinge " << r.stage3_synthetic_hinge
            << " seconds " << r.seconds << "\n";
  EXPECT_LT(m.pose_mae_deg, kMaxPoseMaeDeg);
  EXPECT_LT(m.jaw_mae, kMaxJawMae);
  EXPECT_LT(m.weight_rmse, kMaxWeightRmse);
  EXPECT_LT(m.landmark_error, kMaxLandmarkError);
  EXPECT_LT(m.pose_mae_deg * kMinPoseJawGainOverMean, base.pose_mae_deg);
  EXPECT_LT(m.jaw_mae * kMinPoseJawGainOverMean, base.jaw_mae);
  EXPECT_LT(m.weight_rmse * kMinWeightLandmarkGainOverMean, base.weight_rmse);
  EXPECT_LT(m.landmark_error * kMinWeightLandmarkGainOverMean, base.landmark_error);
  // The report holds the training losses of every stage (no real set: no real hinge).
  EXPECT_GT(r.stage1_pose, 0);
  EXPECT_GT(r.stage2_landmark_hinge, 0);
  EXPECT_GT(r.stage3_pose, 0);
  EXPECT_EQ(r.stage3_real_hinge, 0);
  EXPECT_EQ(r.synthetic_poses_clamped, 0);
  EXPECT_GT(r.seconds, 0);
  EXPECT_GT(r.stage1_seconds, 0);
  EXPECT_GT(r.stage3_seconds, 0);
}

TEST(CompareToLabelsTest, MeasuresWhatItSays) {
  SyntheticExample a, b;
  a.weights = Eigen::VectorXf::Zero(kNumControls);
  b.weights = Eigen::VectorXf::Constant(kNumControls, 0.5f);
  a.pitch_deg = 1;
  b.yaw_deg = -10;
  Prediction pa, pb;
  pa.weights = a.weights;
  pa.weights[JawControls()[3]] = 0.4f;  // jawOpen off by 0.4
  pa.pitch_deg = 4;                     // 3 degrees on one angle: 1 degree pose error
  pb.weights = b.weights.array() + 0.1f;  // every weight off by 0.1
  pb.yaw_deg = -10;
  pb.roll_deg = 6;                        // 2 degrees pose error
  absl::StatusOr<LabelErrors> e = CompareToLabels({pa, pb}, {a, b});
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ(e->samples, 2);
  EXPECT_NEAR(e->pose_mae_deg, 1.5, 1e-9);
  EXPECT_NEAR(e->jaw_open_mae, (0.4 + 0.1) / 2, 1e-6);
  EXPECT_NEAR(e->weights_rmse, (0.4 / std::sqrt(52.0) + 0.1) / 2, 1e-6);
  EXPECT_EQ(CompareToLabels({pa}, {a, b}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CompareToLabels({}, {}).status().code(), absl::StatusCode::kInvalidArgument);
  pa.weights.resize(3);
  EXPECT_EQ(CompareToLabels({pa, pb}, {a, b}).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(RegressorTest, PredictionsAreInRange) {
  ASSERT_NE(model_, nullptr);
  absl::StatusOr<std::vector<Prediction>> pred = model_->Predict(test_e_.topRows(20));
  ASSERT_TRUE(pred.ok()) << pred.status();
  for (const Prediction& p : *pred) {
    EXPECT_LE(std::abs(p.yaw_deg), model_->options().yaw_range_deg);
    ASSERT_EQ(p.weights.size(), kNumControls);
    EXPECT_GE(p.weights.minCoeff(), 0);
    EXPECT_LE(p.weights.maxCoeff(), 1);
    EXPECT_GE(p.landmarks.minCoeff(), 0);
    EXPECT_LE(p.landmarks.maxCoeff(), 1);
  }
  absl::StatusOr<std::vector<Prediction>> none = model_->Predict(Embeddings(0, 128));
  ASSERT_TRUE(none.ok()) << none.status();
  EXPECT_TRUE(none->empty());
}

TEST_F(RegressorTest, BytesRoundTripGivesIdenticalPredictions) {
  ASSERT_NE(model_, nullptr);
  absl::StatusOr<std::string> bytes = model_->ToBytes();
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  absl::StatusOr<std::unique_ptr<Regressor>> loaded = Regressor::FromBytes(*bytes, 1);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ((*loaded)->embedding_dim(), 128);
  EXPECT_EQ((*loaded)->options().expression_hidden, SmallOptions().expression_hidden);
  EXPECT_EQ((*loaded)->options().stage1_steps, SmallOptions().stage1_steps);
  EXPECT_EQ((*loaded)->options().stage3_learning_rate_scale,
            SmallOptions().stage3_learning_rate_scale);
  EXPECT_EQ((*loaded)->report().seconds, 0);
  absl::StatusOr<std::unique_ptr<Regressor>> truncated =
      Regressor::FromBytes(bytes->substr(0, bytes->size() / 2));
  EXPECT_EQ(truncated.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(truncated.status().message(), HasSubstr("regressor model"));
  const Embeddings e = test_e_.topRows(50);
  absl::StatusOr<std::vector<Prediction>> a = model_->Predict(e);
  absl::StatusOr<std::vector<Prediction>> b = (*loaded)->Predict(e);
  ASSERT_TRUE(a.ok() && b.ok());
  for (size_t i = 0; i < a->size(); ++i) {
    EXPECT_EQ((*a)[i].pitch_deg, (*b)[i].pitch_deg);
    EXPECT_EQ((*a)[i].yaw_deg, (*b)[i].yaw_deg);
    EXPECT_EQ((*a)[i].roll_deg, (*b)[i].roll_deg);
    EXPECT_EQ((*a)[i].weights, (*b)[i].weights);
    EXPECT_EQ((*a)[i].landmarks, (*b)[i].landmarks);
  }
}

TEST_F(RegressorTest, PredictIsThreadSafe) {
  ASSERT_NE(model_, nullptr);
  const Embeddings e = test_e_.topRows(64);
  absl::StatusOr<std::vector<Prediction>> serial = model_->Predict(e);
  ASSERT_TRUE(serial.ok());
  std::vector<std::vector<Prediction>> results(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int rep = 0; rep < 20; ++rep) {
        absl::StatusOr<std::vector<Prediction>> p = model_->Predict(e);
        if (p.ok()) results[t] = *std::move(p);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (const auto& r : results) {
    ASSERT_EQ(r.size(), serial->size());
    for (size_t i = 0; i < r.size(); ++i) {
      EXPECT_NEAR(r[i].yaw_deg, (*serial)[i].yaw_deg, 1e-4);
      EXPECT_TRUE(r[i].weights.isApprox((*serial)[i].weights, 1e-5f));
    }
  }
}

TEST_F(RegressorTest, WrongEmbeddingWidthIsInvalidArgument) {
  ASSERT_NE(model_, nullptr);
  absl::StatusOr<std::vector<Prediction>> p = model_->Predict(Embeddings::Zero(3, 512));
  EXPECT_EQ(p.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(p.status().message(), HasSubstr("512 columns"));
  EXPECT_THAT(p.status().message(), HasSubstr("embedding_dim is 128"));
}

TEST(RegressorBytesTest, JunkIsInvalidArgument) {
  absl::StatusOr<std::unique_ptr<Regressor>> r = Regressor::FromBytes("junk");
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("not a torch archive"));
}

// Stage 3 is what makes out-of-range yaw work (METHOD.md §9): the synthetic set covers
// |yaw| <= 30 deg, the real set (landmarks only) up to 60 deg; fine-tuning through the frozen
// landmark model must cut the yaw error on large-yaw real frames.
TEST(RegressorStage3Test, FineTuningOnRealLandmarksReducesLargeYawError) {
  toy::ToyProblem problem;
  toy::Sampling narrow;
  narrow.max_abs_yaw_deg = 30;
  toy::Sampling wide;
  wide.max_abs_yaw_deg = 60;
  toy::Sampling large;
  large.min_abs_yaw_deg = 40;
  large.max_abs_yaw_deg = 60;
  Embeddings syn_e, real_e, test_e;
  std::vector<SyntheticExample> syn, real_truth, test;
  problem.Draw(1500, narrow, &syn_e, &syn);
  problem.Draw(1500, wide, &real_e, &real_truth);
  problem.Draw(300, large, &test_e, &test);
  const std::vector<RealExample> real = AsReal(real_truth);

  RegressorOptions o = SmallOptions();
  o.stage3_steps = 0;
  absl::StatusOr<std::unique_ptr<Regressor>> before =
      Regressor::Train(syn_e, syn, real_e, real, o);
  ASSERT_TRUE(before.ok()) << before.status();
  o.stage3_steps = 1500;
  absl::StatusOr<std::unique_ptr<Regressor>> after =
      Regressor::Train(syn_e, syn, real_e, real, o);
  ASSERT_TRUE(after.ok()) << after.status();
  const Metrics m0 = Evaluate(*(*before)->Predict(test_e), test);
  const Metrics m1 = Evaluate(*(*after)->Predict(test_e), test);
  std::cout << "large-yaw real, stages 1-2: " << m0 << "\nlarge-yaw real, stages 1-3: " << m1
            << "\nstage 3 real hinge " << (*after)->report().stage3_real_hinge << "\n";
  // Measured over 4 seeds: yaw MAE 9.0 - 9.6 deg -> 4.4 - 5.3 deg (1.76 - 2.04x).
  constexpr double kMinYawErrorReduction = 1.3;
  EXPECT_LT(m1.yaw_mae_deg * kMinYawErrorReduction, m0.yaw_mae_deg);
  EXPECT_GT((*after)->report().stage3_real_hinge, 0);
}

// Real frames whose embeddings are not the synthetic ones' (half of each real embedding is
// another column's value, plus an offset: the domain gap of an imperfect swap). With pseudo-labels on the real frames (the truth with a landmark
// solver's size of error), stage 3 learns the shifted domain; the test set is drawn apart
// (held out) and shifted alike.
TEST(RegressorStage3Test, PseudoLabelsOnRealFramesBridgeADomainGap) {
  auto [syn_e, real_e, test_e, syn, real_truth, test] = DrawToySets(600);
  std::mt19937 rng(11);
  std::normal_distribution<float> g(0, 1);
  const int dim = static_cast<int>(syn_e.cols());
  Eigen::RowVectorXf offset(dim);
  for (int c = 0; c < dim; ++c) offset[c] = 0.5f * g(rng);
  std::vector<int> perm(dim);
  for (int c = 0; c < dim; ++c) perm[c] = c;
  std::shuffle(perm.begin(), perm.end(), rng);
  for (Embeddings* e : {&real_e, &test_e}) {
    const Embeddings orig = *e;
    for (int c = 0; c < dim; ++c) e->col(c) = 0.2f * orig.col(c) + 0.8f * orig.col(perm[c]);
    e->rowwise() += offset;
  }
  std::vector<RealExample> real = AsReal(real_truth);
  for (size_t i = 0; i < real.size(); ++i) {
    RealExample& r = real[i];
    if (i % 5 == 0) continue;  // some frames have no label (no landmark solve)
    r.labelled = true;
    r.pitch_deg = real_truth[i].pitch_deg + g(rng);
    r.yaw_deg = real_truth[i].yaw_deg + g(rng);
    r.roll_deg = real_truth[i].roll_deg + g(rng);
    r.weights = real_truth[i].weights;
    for (int c = 0; c < kNumControls; ++c) {
      r.weights[c] = std::clamp(r.weights[c] + 0.03f * g(rng), 0.f, 1.f);
    }
  }
  RegressorOptions o = SmallOptions();
  o.stage3_steps = 600;
  absl::StatusOr<std::unique_ptr<Regressor>> hinge_only =
      Regressor::Train(syn_e, syn, real_e, real, o);
  ASSERT_TRUE(hinge_only.ok()) << hinge_only.status();
  o.real_label_weight = 5;
  absl::StatusOr<std::unique_ptr<Regressor>> labelled =
      Regressor::Train(syn_e, syn, real_e, real, o);
  ASSERT_TRUE(labelled.ok()) << labelled.status();
  const Metrics m0 = Evaluate(*(*hinge_only)->Predict(test_e), test);
  const Metrics m1 = Evaluate(*(*labelled)->Predict(test_e), test);
  std::cout << "shifted real, hinge only: " << m0 << "\nshifted real, pseudo-labels: " << m1
            << "\nstage 3 real label loss " << (*labelled)->report().stage3_real_label << "\n";
  EXPECT_EQ((*labelled)->report().real_labelled, 480);
  EXPECT_GT((*labelled)->report().stage3_real_label, 0);
  EXPECT_EQ((*hinge_only)->report().stage3_real_label, 0);
  // Measured (this seed, 600 stage-3 steps): jaw MAE 0.087 -> 0.073 (1.2x), weight RMSE
  // 0.201 -> 0.148 (1.36x), pose 3.44 -> 3.29 deg (the landmark hinge already carries the
  // toy's pose).
  EXPECT_LT(m1.jaw_mae * 1.08, m0.jaw_mae);
  EXPECT_LT(m1.weight_rmse * 1.1, m0.weight_rmse);
  EXPECT_LT(m1.pose_mae_deg, 1.05 * m0.pose_mae_deg);
}

// Real embeddings that are an affine map of the synthetic ones per dimension (scaled and
// offset: the moments of another domain). Standardised by the real frames' own statistics
// they read like synthetic ones again; by the synthetic statistics they do not. The real
// statistics survive ToBytes / FromBytes.
TEST(RegressorStandardizationTest, RealStatisticsUndoAPerDimensionAffineShift) {
  auto [syn_e, real_e, test_e, syn, real_truth, test] = DrawToySets(400);
  std::mt19937 rng(5);
  std::normal_distribution<float> g(0, 1);
  const int dim = static_cast<int>(syn_e.cols());
  Eigen::RowVectorXf scale(dim), offset(dim);
  for (int c = 0; c < dim; ++c) {
    scale[c] = 2.f + std::abs(g(rng));
    offset[c] = 2.f * g(rng);
  }
  const auto shift = [&](const Embeddings& e) {
    Embeddings out = e.array().rowwise() * scale.array();
    out.rowwise() += offset;
    return out;
  };
  RegressorOptions o = SmallOptions();
  o.standardize_real_separately = true;
  absl::StatusOr<std::unique_ptr<Regressor>> model =
      Regressor::Train(syn_e, syn, shift(real_e), AsReal(real_truth), o);
  ASSERT_TRUE(model.ok()) << model.status();
  using Domain = Regressor::Domain;
  const Embeddings shifted_test = shift(test_e);
  const Metrics plain = Evaluate(*(*model)->Predict(test_e, Domain::kSynthetic), test);
  const Metrics real_stats = Evaluate(*(*model)->Predict(shifted_test, Domain::kReal), test);
  const Metrics synthetic_stats =
      Evaluate(*(*model)->Predict(shifted_test, Domain::kSynthetic), test);
  std::cout << "unshifted, synthetic statistics: " << plain
            << "\nshifted, real statistics: " << real_stats
            << "\nshifted, synthetic statistics: " << synthetic_stats << "\n";
  EXPECT_LT(real_stats.jaw_mae, 1.2 * plain.jaw_mae);
  EXPECT_LT(real_stats.weight_rmse, 1.2 * plain.weight_rmse);
  EXPECT_LT(real_stats.pose_mae_deg, 1.2 * plain.pose_mae_deg + 0.5);
  EXPECT_GT(synthetic_stats.weight_rmse, 1.5 * real_stats.weight_rmse);

  absl::StatusOr<std::string> bytes = (*model)->ToBytes();
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  absl::StatusOr<std::unique_ptr<Regressor>> loaded = Regressor::FromBytes(*bytes, 1);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_TRUE((*loaded)->options().standardize_real_separately);
  EXPECT_TRUE((*model)->report().real_standardized_separately);
  const Embeddings e = shifted_test.topRows(20);
  for (Domain d : {Domain::kReal, Domain::kSynthetic}) {
    absl::StatusOr<std::vector<Prediction>> a = (*model)->Predict(e, d);
    absl::StatusOr<std::vector<Prediction>> b = (*loaded)->Predict(e, d);
    ASSERT_TRUE(a.ok() && b.ok());
    for (size_t i = 0; i < a->size(); ++i) EXPECT_EQ((*a)[i].weights, (*b)[i].weights);
  }
}

// A still clip: every real frame is one face plus a little noise. Its own deviation is
// that noise; standardising by it would blow the noise up to the synthetic set's spread and
// the predictions would jitter. The real statistics never divide by less than the synthetic
// deviation, so the predictions on the still frames spread about as much as without the option.
TEST(RegressorStandardizationTest, AStillClipsNoiseIsNotMagnified) {
  toy::ToyProblem problem;
  Embeddings syn_e, face_e;
  std::vector<SyntheticExample> syn, face;
  problem.Draw(600, toy::Sampling(), &syn_e, &syn);
  problem.Draw(1, toy::Sampling(), &face_e, &face);
  constexpr int kFrames = 100;
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0, 2e-3f);
  Embeddings still(kFrames, syn_e.cols());
  for (int i = 0; i < kFrames; ++i) {
    still.row(i) = face_e.row(0);
    for (int c = 0; c < still.cols(); ++c) still(i, c) += g(rng);
  }
  const std::vector<RealExample> real = AsReal(std::vector<SyntheticExample>(kFrames, face[0]));
  RegressorOptions o = SmallOptions();
  o.stage1_steps = 600;
  o.stage2_steps = 300;
  o.stage3_steps = 100;
  // RMS frame-to-frame change of the predicted weights over the still frames.
  const auto jitter = [&](bool separately) {
    o.standardize_real_separately = separately;
    absl::StatusOr<std::unique_ptr<Regressor>> model =
        Regressor::Train(syn_e, syn, still, real, o);
    EXPECT_TRUE(model.ok()) << model.status();
    if (!model.ok()) return 1e9;
    absl::StatusOr<std::vector<Prediction>> p = (*model)->Predict(still);
    EXPECT_TRUE(p.ok()) << p.status();
    double sum = 0;
    for (int i = 1; i < kFrames; ++i) {
      sum += ((*p)[i].weights - (*p)[i - 1].weights).squaredNorm() / kNumControls;
    }
    return std::sqrt(sum / (kFrames - 1));
  };
  const double shared = jitter(false);
  const double own = jitter(true);
  std::cout << "still clip, weights' RMS change per frame: synthetic statistics " << shared
            << ", real statistics " << own << "\n";
  // Measured: 0.00077 with the synthetic statistics, 0.0021 with the real ones; dividing by
  // the still frames' own deviation instead gave 0.24.
  EXPECT_GT(shared, 0);
  EXPECT_LT(own, 5 * shared);
}

class RegressorInputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    toy::ToyProblem problem(16);
    problem.Draw(40, toy::Sampling(), &e_, &syn_);
    o_.pose_hidden = o_.jaw_hidden = o_.expression_hidden = o_.landmark_hidden = {16};
    o_.stage1_steps = o_.stage2_steps = o_.stage3_steps = 20;
    o_.batch_size = 8;
    o_.num_threads = 1;
  }
  absl::Status TrainStatus() {
    return Regressor::Train(e_, syn_, real_e_, real_, o_).status();
  }
  Embeddings e_, real_e_;
  std::vector<SyntheticExample> syn_;
  std::vector<RealExample> real_;
  RegressorOptions o_;
};

TEST_F(RegressorInputTest, MismatchedRowsAreInvalidArgument) {
  syn_.pop_back();
  const absl::Status s = TrainStatus();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("has 40 rows but there are 39 synthetic examples"));
}

TEST_F(RegressorInputTest, MismatchedRealWidthIsInvalidArgument) {
  real_e_ = Embeddings::Zero(2, 15);
  real_.resize(2);
  for (RealExample& r : real_) r.landmarks.setConstant(0.5f);
  const absl::Status s = TrainStatus();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("real_embeddings has 15 columns"));
}

TEST_F(RegressorInputTest, WrongWeightCountIsInvalidArgument) {
  syn_[3].weights.resize(51);
  const absl::Status s = TrainStatus();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("synthetic[3].weights has 51 entries"));
}

TEST_F(RegressorInputTest, BadPseudoLabelIsInvalidArgument) {
  real_e_ = e_.topRows(3);
  real_.resize(3);
  for (RealExample& r : real_) r.landmarks.setConstant(0.5f);
  real_[1].labelled = true;
  real_[1].weights = Eigen::VectorXf::Constant(kNumControls, 0.5f);
  EXPECT_TRUE(TrainStatus().ok());
  real_[1].weights[4] = 1.5f;
  absl::Status s = TrainStatus();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("real[1] is labelled"));
  real_[1].weights.resize(10);
  EXPECT_THAT(TrainStatus().message(), HasSubstr("real[1] is labelled"));
  real_[1].weights = Eigen::VectorXf::Constant(kNumControls, 0.5f);
  real_[1].yaw_deg = std::nan("");
  s = TrainStatus();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("real[1].yaw_deg is not finite"));
  o_.real_label_weight = -1;
  real_[1].yaw_deg = 0;
  EXPECT_THAT(TrainStatus().message(), HasSubstr("real_label_weight"));
}

TEST_F(RegressorInputTest, NanIsInvalidArgument) {
  e_(5, 2) = std::nanf("");
  absl::Status s = TrainStatus();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("synthetic_embeddings contains NaN"));
  e_(5, 2) = 0;
  syn_[7].landmarks(3, 1) = std::nanf("");
  s = TrainStatus();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("synthetic[7].landmarks contains NaN"));
}

TEST_F(RegressorInputTest, PoseOutsideRangeIsClampedAndCounted) {
  syn_[2].yaw_deg = 120;
  syn_[4].pitch_deg = -50;
  syn_[4].roll_deg = 46;
  absl::StatusOr<std::unique_ptr<Regressor>> r =
      Regressor::Train(e_, syn_, real_e_, real_, o_);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ((*r)->report().synthetic_poses_clamped, 2);
  syn_[5].roll_deg = std::nan("");
  const absl::Status s = TrainStatus();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("synthetic[5].roll_deg is not finite"));
}

TEST_F(RegressorInputTest, CancelGivesCancelled) {
  CancelToken cancel;
  double last_fraction = -1;
  const absl::Status s =
      Regressor::Train(e_, syn_, real_e_, real_, o_, &cancel,
                       [&](double fraction, const std::string& message) {
                         last_fraction = fraction;
                         if (message.find("stage 2/3") != std::string::npos) cancel.Cancel();
                       })
          .status();
  EXPECT_EQ(s.code(), absl::StatusCode::kCancelled);
  EXPECT_THAT(s.message(), HasSubstr("stage 2"));
  EXPECT_GT(last_fraction, 0.3);
  EXPECT_LT(last_fraction, 0.5);
}

TEST_F(RegressorInputTest, ProgressCoversAllStagesAndSameSeedIsDeterministic) {
  std::vector<double> fractions;
  absl::StatusOr<std::unique_ptr<Regressor>> a = Regressor::Train(
      e_, syn_, real_e_, real_, o_, nullptr,
      [&](double f, const std::string&) { fractions.push_back(f); });
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_FALSE(fractions.empty());
  EXPECT_EQ(fractions.front(), 0);
  EXPECT_EQ(fractions.back(), 1);
  EXPECT_TRUE(std::is_sorted(fractions.begin(), fractions.end()));
  absl::StatusOr<std::unique_ptr<Regressor>> b = Regressor::Train(e_, syn_, real_e_, real_, o_);
  ASSERT_TRUE(b.ok()) << b.status();
  const std::vector<Prediction> pa = *(*a)->Predict(e_), pb = *(*b)->Predict(e_);
  for (size_t i = 0; i < pa.size(); ++i) {
    EXPECT_EQ(pa[i].yaw_deg, pb[i].yaw_deg);
    EXPECT_EQ(pa[i].weights, pb[i].weights);
  }
}

// Mean |error| of the 52 weights on the test entries whose truth is exactly 0 (rest) and on
// the others (active), and the fraction of rest entries predicted exactly 0.
struct RestActive {
  double rest_mae = 0, active_mae = 0, rest_exact_zero = 0;
};
RestActive ScoreRestActive(const std::vector<Prediction>& pred,
                           const std::vector<SyntheticExample>& truth) {
  RestActive r;
  int rest = 0, active = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    for (int c = 0; c < kNumControls; ++c) {
      const double t = truth[i].weights[c], p = pred[i].weights[c];
      EXPECT_GE(p, 0);
      EXPECT_LE(p, 1);
      if (t == 0) {
        r.rest_mae += std::abs(p);
        r.rest_exact_zero += p == 0 ? 1 : 0;
        ++rest;
      } else {
        r.active_mae += std::abs(p - t);
        ++active;
      }
    }
  }
  r.rest_mae /= rest;
  r.rest_exact_zero /= rest;
  r.active_mae /= active;
  return r;
}

// The toy's weights are 0 three times in four. A plain sigmoid never outputs 0 and its
// squared-loss gradient vanishes near it; with a margin the rest weights reach 0.
TEST(RegressorOutputMarginTest, RestWeightsReachZeroWithoutLosingActiveOnes) {
  const ToySets t = DrawToySets(0);
  const Embeddings& test_e = t.test_e;
  const std::vector<SyntheticExample>& test = t.test;
  RegressorOptions plain = SmallOptions(), margin = SmallOptions();
  margin.weight_output_margin = 0.1;
  auto a = Regressor::Train(t.syn_e, t.syn, Embeddings(), {}, plain);
  auto b = Regressor::Train(t.syn_e, t.syn, Embeddings(), {}, margin);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  const RestActive ra = ScoreRestActive(*(*a)->Predict(test_e), test);
  const RestActive rb = ScoreRestActive(*(*b)->Predict(test_e), test);
  std::cout << "plain sigmoid: rest MAE " << ra.rest_mae << " (exact 0: " << ra.rest_exact_zero
            << "), active MAE " << ra.active_mae << "\nmargin 0.1: rest MAE " << rb.rest_mae
            << " (exact 0: " << rb.rest_exact_zero << "), active MAE " << rb.active_mae << "\n";
  EXPECT_LT(rb.rest_mae, kRestGain * ra.rest_mae);
  EXPECT_GT(rb.rest_exact_zero, kMinExactZero);
  EXPECT_LT(ra.rest_exact_zero, 0.01);
  EXPECT_LT(rb.active_mae, kActiveSlack * ra.active_mae);

  // The margin is stored with the model: a round trip predicts bit for bit.
  absl::StatusOr<std::string> bytes = (*b)->ToBytes();
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  absl::StatusOr<std::unique_ptr<Regressor>> loaded = Regressor::FromBytes(*bytes, 1);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ((*loaded)->options().weight_output_margin, 0.1);
  const std::vector<Prediction> pb = *(*b)->Predict(test_e), pl = *(*loaded)->Predict(test_e);
  for (size_t i = 0; i < pb.size(); ++i) EXPECT_EQ(pb[i].weights, pl[i].weights);
}

std::vector<NormalizedLandmarks> LandmarksOf(const std::vector<SyntheticExample>& s) {
  std::vector<NormalizedLandmarks> m;
  for (const SyntheticExample& e : s) m.push_back(e.landmarks);
  return m;
}

// RegressorOptions::landmark_inputs on a toy whose embedding is mostly noise (sigma 0.5 on
// tanh features): the landmarks carry the pose and most of the expression, and reading them
// must pay where the embedding alone cannot.
TEST(RegressorLandmarkInputTest, LandmarksHelpWhereTheEmbeddingIsNoisy) {
  toy::ToyProblem problem(128, /*noise=*/0.5);
  Embeddings syn_e, test_e;
  std::vector<SyntheticExample> syn, test;
  problem.Draw(1500, toy::Sampling(), &syn_e, &syn);
  problem.Draw(300, toy::Sampling(), &test_e, &test);
  RegressorOptions plain = SmallOptions(), with = SmallOptions();
  plain.stage3_steps = with.stage3_steps = 0;
  with.landmark_inputs = true;
  auto a = Regressor::Train(syn_e, syn, Embeddings(), {}, plain);
  auto b = Regressor::Train(syn_e, syn, Embeddings(), {}, with);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_FALSE((*a)->reads_landmarks());
  EXPECT_TRUE((*b)->reads_landmarks());
  EXPECT_EQ((*b)->embedding_dim(), 128);  // the landmark columns are the regressor's own
  const Metrics ma = Evaluate(*(*a)->Predict(test_e), test);
  absl::StatusOr<std::vector<Prediction>> pb = (*b)->Predict(test_e, LandmarksOf(test));
  ASSERT_TRUE(pb.ok()) << pb.status();
  const Metrics mb = Evaluate(*pb, test);
  std::cout << "noisy embedding alone: " << ma << "\nwith landmark inputs: " << mb << "\n";
  // Measured: pose 5.51 -> 1.27 deg, jaw 0.073 -> 0.034, weight RMSE 0.167 -> 0.091.
  EXPECT_LT(mb.pose_mae_deg, 0.7 * ma.pose_mae_deg);
  EXPECT_LT(mb.jaw_mae, 0.8 * ma.jaw_mae);
  EXPECT_LT(mb.weight_rmse, ma.weight_rmse);

  // Stored with the model: a round trip reads the landmarks and predicts bit for bit.
  absl::StatusOr<std::string> bytes = (*b)->ToBytes();
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  absl::StatusOr<std::unique_ptr<Regressor>> loaded = Regressor::FromBytes(*bytes, 1);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_TRUE((*loaded)->reads_landmarks());
  EXPECT_EQ((*loaded)->embedding_dim(), 128);
  absl::StatusOr<std::vector<Prediction>> pl = (*loaded)->Predict(test_e, LandmarksOf(test));
  ASSERT_TRUE(pl.ok()) << pl.status();
  for (size_t i = 0; i < pl->size(); ++i) EXPECT_EQ((*pb)[i].weights, (*pl)[i].weights);

  // Without one landmark set per row, or with a bad one: INVALID_ARGUMENT, nothing guessed.
  absl::StatusOr<std::vector<Prediction>> none = (*b)->Predict(test_e);
  EXPECT_EQ(none.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(none.status().message(), HasSubstr("0 landmark sets for 300 embeddings"));
  std::vector<NormalizedLandmarks> bad = LandmarksOf(test);
  bad[7](3, 1) = std::nanf("");
  EXPECT_EQ((*b)->Predict(test_e, bad).status().code(), absl::StatusCode::kInvalidArgument);
  // A regressor that does not read landmarks ignores them.
  absl::StatusOr<std::vector<Prediction>> ignored = (*a)->Predict(test_e, LandmarksOf(test));
  ASSERT_TRUE(ignored.ok()) << ignored.status();
  EXPECT_EQ((*ignored)[0].weights, (*(*a)->Predict(test_e))[0].weights);
}

// An empty embedding with landmark_inputs: the MLPs read the landmarks alone (what the
// TrackMotion service's pseudo-label model is). Without landmark_inputs it is refused.
TEST(RegressorLandmarkInputTest, TheLandmarksAloneWithAnEmptyEmbedding) {
  toy::ToyProblem problem(128, /*noise=*/0.5);
  Embeddings syn_e, test_e;
  std::vector<SyntheticExample> syn, test;
  problem.Draw(1500, toy::Sampling(), &syn_e, &syn);
  problem.Draw(300, toy::Sampling(), &test_e, &test);
  RegressorOptions o = SmallOptions();
  o.stage3_steps = 0;
  const Embeddings none(static_cast<int>(syn.size()), 0);
  EXPECT_EQ(Regressor::Train(none, syn, Embeddings(), {}, o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o.landmark_inputs = true;
  auto model = Regressor::Train(none, syn, Embeddings(), {}, o);
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_EQ((*model)->embedding_dim(), 0);
  absl::StatusOr<std::vector<Prediction>> p =
      (*model)->Predict(Embeddings(static_cast<int>(test.size()), 0), LandmarksOf(test));
  ASSERT_TRUE(p.ok()) << p.status();
  const Metrics m = Evaluate(*p, test);
  std::cout << "landmarks alone: " << m << "\n";
  // The toy's landmarks are exact projections of pose, jaw and mouth: they carry the jaw
  // (measured: pose 1.2 deg, jaw MAE 0.03; the noisy embedding alone above 0.073).
  EXPECT_LT(m.jaw_mae, 0.06);
  EXPECT_LT(m.pose_mae_deg, 3.0);
  // A row count that does not match the landmarks is refused.
  EXPECT_EQ((*model)->Predict(Embeddings(3, 0), LandmarksOf(test)).status().code(),
            absl::StatusCode::kInvalidArgument);
  // It survives its bytes (the TrackMotion service stores such models).
  absl::StatusOr<std::string> bytes = (*model)->ToBytes();
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  auto loaded = Regressor::FromBytes(*bytes, 1);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ((*loaded)->embedding_dim(), 0);
  const std::vector<Prediction> q =
      *(*loaded)->Predict(Embeddings(static_cast<int>(test.size()), 0), LandmarksOf(test));
  for (size_t i = 0; i < test.size(); ++i) EXPECT_EQ(q[i].weights, (*p)[i].weights) << i;
}

// shared_statistics_columns: the last embedding columns carry a quantity in the same units
// on both domains (here the jaw itself, as another model's estimate would). The real rows are
// a clip whose jaw is open throughout, its embedding offset: standardised by the clip's own
// statistics those columns lose the clip's mean (its average jaw); kept on the synthetic
// statistics they read it.
TEST(RegressorSharedColumnsTest, TheClipsMeanSurvivesInSharedColumns) {
  toy::ToyProblem problem(64, /*noise=*/0.5);
  Embeddings syn_e0, real_e0, test_e0;
  std::vector<SyntheticExample> syn, real_truth, test;
  problem.Draw(1500, toy::Sampling(), &syn_e0, &syn);
  toy::Sampling open;
  open.max_abs_yaw_deg = 20;
  problem.Draw(400, open, &real_e0, &real_truth);
  problem.Draw(200, open, &test_e0, &test);
  const int jaw_open = JawControls()[3];
  const auto with_jaw = [&](std::vector<SyntheticExample>* v, const Embeddings& e0, bool opened,
                            Embeddings* e) {
    e->resize(e0.rows(), e0.cols() + 1);
    for (size_t i = 0; i < v->size(); ++i) {
      SyntheticExample& x = (*v)[i];
      if (opened) {
        x.weights[jaw_open] = 0.6f + 0.4f * x.weights[jaw_open];
        e->row(i).head(e0.cols()) = problem.Embed(x).array() + 0.7f;
      } else {
        e->row(i).head(e0.cols()) = e0.row(i);
      }
      (*e)(i, e0.cols()) = x.weights[jaw_open];
    }
  };
  Embeddings syn_e, real_e, test_e;
  with_jaw(&syn, syn_e0, false, &syn_e);
  with_jaw(&real_truth, real_e0, true, &real_e);
  with_jaw(&test, test_e0, true, &test_e);
  RegressorOptions o = SmallOptions();
  o.standardize_real_separately = true;
  o.stage3_steps = 100;
  const auto jaw_open_mae = [&](int shared) {
    o.shared_statistics_columns = shared;
    auto model = Regressor::Train(syn_e, syn, real_e, AsReal(real_truth), o);
    EXPECT_TRUE(model.ok()) << model.status();
    if (!model.ok()) return 1.0;
    const std::vector<Prediction> p = *(*model)->Predict(test_e);
    double mae = 0;
    for (size_t i = 0; i < test.size(); ++i) {
      mae += std::abs(p[i].weights[jaw_open] - test[i].weights[jaw_open]) / test.size();
    }
    return mae;
  };
  const double own = jaw_open_mae(0), shared = jaw_open_mae(1);
  std::cout << "open-jaw clip: jawOpen MAE " << own << " with the jaw column on the clip's own "
            << "statistics, " << shared << " on the synthetic ones\n";
  // Measured: 0.549 on the clip's own statistics, 0.275 on the synthetic ones (the
  // embedding's columns, on the clip's statistics, still read an average jaw).
  EXPECT_LT(shared, 0.65 * own);
  o.shared_statistics_columns = 66;
  EXPECT_EQ(Regressor::Train(syn_e, syn, real_e, AsReal(real_truth), o).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// With standardize_real_separately the real embedding columns lose the clip's mean, which
// is its average expression; the landmark columns keep the synthetic statistics, so a clip
// whose jaw is open throughout is still read open. Real frames and test frames come from the
// same open-jaw sampling; the real embeddings are offset (a domain gap the clip's own
// statistics undo).
TEST(RegressorLandmarkInputTest, AClipsAverageExpressionSurvivesItsOwnStatistics) {
  toy::ToyProblem problem(128, /*noise=*/0.3);
  Embeddings syn_e, real_e, test_e;
  std::vector<SyntheticExample> syn, real_truth, test;
  problem.Draw(1500, toy::Sampling(), &syn_e, &syn);
  toy::Sampling open;
  open.max_abs_yaw_deg = 20;
  problem.Draw(400, open, &real_e, &real_truth);
  problem.Draw(200, open, &test_e, &test);
  const int jaw_open = JawControls()[3];
  const auto open_jaw = [&](std::vector<SyntheticExample>* v, Embeddings* e) {
    for (size_t i = 0; i < v->size(); ++i) {
      SyntheticExample& x = (*v)[i];
      x.weights[jaw_open] = 0.6f + 0.4f * x.weights[jaw_open];
      x.landmarks = problem.Landmarks(x);
      e->row(i) = problem.Embed(x).array() + 0.7f;
    }
  };
  open_jaw(&real_truth, &real_e);
  open_jaw(&test, &test_e);
  RegressorOptions o = SmallOptions();
  o.standardize_real_separately = true;
  o.stage3_steps = 300;
  const auto jaw_open_mae = [&](bool landmark_inputs) {
    o.landmark_inputs = landmark_inputs;
    auto model = Regressor::Train(syn_e, syn, real_e, AsReal(real_truth), o);
    EXPECT_TRUE(model.ok()) << model.status();
    if (!model.ok()) return 1.0;
    absl::StatusOr<std::vector<Prediction>> p = (*model)->Predict(test_e, LandmarksOf(test));
    EXPECT_TRUE(p.ok()) << p.status();
    double mae = 0;
    for (size_t i = 0; i < test.size(); ++i) {
      mae += std::abs((*p)[i].weights[jaw_open] - test[i].weights[jaw_open]) / test.size();
    }
    return mae;
  };
  const double without = jaw_open_mae(false), with = jaw_open_mae(true);
  std::cout << "open-jaw clip, its own statistics: jawOpen MAE embedding alone " << without
            << ", with landmark inputs " << with << "\n";
  // Measured: 0.315 from the embedding alone, 0.075 with the landmarks; 0.126 when the
  // landmark columns too were standardised by the clip's own statistics.
  EXPECT_LT(with, 0.5 * without);
  EXPECT_LT(with, 0.1);
}

// A toy whose frames' landmarks come from a noisy detector (the mouth and jaw line noisier,
// as dlib's) and whose embedding is informative, with a still face: one test frame's
// embedding with 100 fresh detections of its landmarks.
class NoisyDetectorToy : public ::testing::Test {
 protected:
  static constexpr int kStill = 100;

  void SetUp() override {
    problem_.Draw(1500, toy::Sampling(), &syn_e_, &syn_);
    problem_.Draw(300, toy::Sampling(), &test_e_, &test_);
    noise_iod_.assign(kNumLandmarks, 0.06);
    for (int k = 0; k < 17; ++k) noise_iod_[k] = 0.16;  // jaw line
    for (int k = 48; k < 68; ++k) noise_iod_[k] = 0.1;  // mouth
    for (const SyntheticExample& t : test_) detected_.push_back(Detect(t.landmarks));
    still_e_ = test_e_.row(0).replicate(kStill, 1);
    for (int i = 0; i < kStill; ++i) still_.push_back(Detect(test_[0].landmarks));
    exact_ = SmallOptions();
    exact_.stage3_steps = 0;
    exact_.landmark_inputs = true;
  }

  NormalizedLandmarks Detect(NormalizedLandmarks m) {
    const float iod = (m.row(36) - m.row(45)).norm();
    for (int k = 0; k < kNumLandmarks; ++k) {
      for (int c = 0; c < 2; ++c) m(k, c) += g_(rng_) * noise_iod_[k] * iod / std::sqrt(2.f);
    }
    return m;
  }

  // RMS deviation of the 52 weights from their mean over the still face's frames (their
  // embeddings still_e_, or `embeddings` with columns of its own).
  double StillSpread(const Regressor& model, const Embeddings* embeddings = nullptr) {
    const std::vector<Prediction> p =
        *model.Predict(embeddings != nullptr ? *embeddings : still_e_, still_);
    Eigen::VectorXf mean = Eigen::VectorXf::Zero(kNumControls);
    for (const Prediction& x : p) mean += x.weights / kStill;
    double spread = 0;
    for (const Prediction& x : p) spread += (x.weights - mean).squaredNorm();
    return std::sqrt(spread / (kStill * kNumControls));
  }

  toy::ToyProblem problem_{128, /*noise=*/0.1};
  std::mt19937 rng_{11};
  std::normal_distribution<float> g_{0, 1};
  Embeddings syn_e_, test_e_, still_e_;
  std::vector<SyntheticExample> syn_, test_;
  std::vector<double> noise_iod_;
  std::vector<NormalizedLandmarks> detected_, still_;
  RegressorOptions exact_;
};

// landmark_input_noise_iod: trained on exact synthetic landmarks the MLPs pass the
// detector's noise on to the weights (jitter on a still face); trained with that noise they
// lean on the embedding where a landmark is unreliable.
TEST_F(NoisyDetectorToy, TrainingWithTheDetectorsNoiseDampsItsJitter) {
  RegressorOptions noisy = exact_;
  noisy.landmark_input_noise_iod = noise_iod_;
  auto a = Regressor::Train(syn_e_, syn_, Embeddings(), {}, exact_);
  auto b = Regressor::Train(syn_e_, syn_, Embeddings(), {}, noisy);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  const Metrics ma = Evaluate(*(*a)->Predict(test_e_, detected_), test_);
  const Metrics mb = Evaluate(*(*b)->Predict(test_e_, detected_), test_);
  const double sa = StillSpread(**a), sb = StillSpread(**b);
  std::cout << "trained on exact landmarks: still-face spread " << sa << "; noisy test "
            << "landmarks: " << ma << "\ntrained with the detector's noise: still-face spread "
            << sb << "; " << mb << "\n";
  // Measured: spread 0.036 -> 0.019; on the noisy test frames jaw MAE 0.0311 -> 0.0302,
  // weight RMSE 0.0797 -> 0.0777 (exact test landmarks: 0.0273 / 0.0738).
  EXPECT_LT(sb, 0.8 * sa);
  EXPECT_LT(mb.jaw_mae, 1.05 * ma.jaw_mae);
  EXPECT_LT(mb.weight_rmse, 1.05 * ma.weight_rmse);
}

// shared_columns_of_landmarks: the last columns are another model's answer from the
// landmarks (here a least-squares read-out of the 52 weights, fitted on the exact synthetic
// landmarks, as the label model reads dlib's). Computed once from the exact landmarks while
// the landmark columns get the detector's noise, they are the one exact input; the MLPs
// follow them and, on a still face, their noise. Recomputed from each batch's noised
// landmarks they carry that noise, and the MLPs lean on the embedding as well.
TEST_F(NoisyDetectorToy, ColumnsDerivedFromNoisedLandmarksDampTheirJitter) {
  const int n = static_cast<int>(syn_.size());
  Eigen::MatrixXf x(n, 2 * kNumLandmarks + 1), y(n, kNumControls);
  for (int i = 0; i < n; ++i) {
    x.row(i) << Eigen::Map<const Eigen::RowVectorXf>(syn_[i].landmarks.data(), 2 * kNumLandmarks),
        1.f;
    y.row(i) = syn_[i].weights.transpose();
  }
  const Eigen::MatrixXf readout =
      (x.transpose() * x + 1e-3f * Eigen::MatrixXf::Identity(x.cols(), x.cols()))
          .ldlt()
          .solve(x.transpose() * y);
  int calls = 0;
  const auto teacher = [&](const std::vector<NormalizedLandmarks>& l) -> absl::StatusOr<Eigen::MatrixXf> {
    ++calls;
    Eigen::MatrixXf out(static_cast<int>(l.size()), kNumControls);
    for (size_t i = 0; i < l.size(); ++i) {
      Eigen::RowVectorXf row(2 * kNumLandmarks + 1);
      row << Eigen::Map<const Eigen::RowVectorXf>(l[i].data(), 2 * kNumLandmarks), 1.f;
      out.row(static_cast<int>(i)) = row * readout;
    }
    return out;
  };
  const auto with_teacher = [&](const Embeddings& e, const std::vector<NormalizedLandmarks>& l) {
    Embeddings out(e.rows(), e.cols() + kNumControls);
    out << e, *teacher(l);
    return out;
  };
  const Embeddings syn_e = with_teacher(syn_e_, LandmarksOf(syn_));
  const Embeddings still_e = with_teacher(still_e_, still_);
  const Embeddings test_e = with_teacher(test_e_, detected_);
  RegressorOptions o = exact_;
  o.landmark_input_noise_iod = noise_iod_;
  o.shared_statistics_columns = kNumControls;
  auto fixed = Regressor::Train(syn_e, syn_, Embeddings(), {}, o);
  calls = 0;
  o.shared_columns_of_landmarks = teacher;
  auto derived = Regressor::Train(syn_e, syn_, Embeddings(), {}, o);
  ASSERT_TRUE(fixed.ok()) << fixed.status();
  ASSERT_TRUE(derived.ok()) << derived.status();
  // Once to check its shape, then once per stage-1 batch (stage 3 is off here).
  EXPECT_EQ(calls, 1 + o.stage1_steps);
  const double sf = StillSpread(**fixed, &still_e), sd = StillSpread(**derived, &still_e);
  const Metrics mf = Evaluate(*(*fixed)->Predict(test_e, detected_), test_);
  const Metrics md = Evaluate(*(*derived)->Predict(test_e, detected_), test_);
  std::cout << "teacher columns exact: still-face spread " << sf << "; noisy test " << mf
            << "\nrecomputed from the noised landmarks: still-face spread " << sd << "; " << md
            << "\n";
  // Measured: spread 0.056 -> 0.024; on the noisy test frames jaw MAE 0.0319 -> 0.0274,
  // weight RMSE 0.085 -> 0.076.
  EXPECT_LT(sd, 0.8 * sf);
  EXPECT_LT(md.jaw_mae, 1.05 * mf.jaw_mae);
  // The trained model forgets the callback (what it captured need not outlive Train).
  EXPECT_FALSE((*derived)->options().shared_columns_of_landmarks);

  // A callback of the wrong width is refused before training; its own error comes back.
  o.shared_columns_of_landmarks = [](const std::vector<NormalizedLandmarks>& l)
      -> absl::StatusOr<Eigen::MatrixXf> { return Eigen::MatrixXf::Zero(l.size(), 3); };
  auto narrow = Regressor::Train(syn_e, syn_, Embeddings(), {}, o);
  EXPECT_EQ(narrow.status().code(), absl::StatusCode::kInvalidArgument) << narrow.status();
  o.shared_columns_of_landmarks = [](const std::vector<NormalizedLandmarks>&)
      -> absl::StatusOr<Eigen::MatrixXf> { return absl::FailedPreconditionError("no model"); };
  EXPECT_EQ(Regressor::Train(syn_e, syn_, Embeddings(), {}, o).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

// real_landmark_input_noise_scale: real frames whose pseudo-labels follow their detections'
// noise (a landmark fit's answers do: here truth plus a fixed linear map of the detection
// error). Stage 3 fitting them teaches the MLPs to follow that noise; fresh noise on the real
// rows' landmark inputs, labels unchanged, teaches them not to.
TEST_F(NoisyDetectorToy, NoiseOnTheRealRowsKeepsStage3FromLearningTheFitsJitter) {
  Embeddings real_e;
  std::vector<SyntheticExample> real_truth;
  problem_.Draw(300, toy::Sampling(), &real_e, &real_truth);
  Eigen::MatrixXf fit_response(kNumControls, 2 * kNumLandmarks);
  for (int r = 0; r < fit_response.rows(); ++r) {
    for (int c = 0; c < fit_response.cols(); ++c) fit_response(r, c) = 2.f * g_(rng_);
  }
  std::vector<RealExample> real(real_truth.size());
  for (size_t i = 0; i < real.size(); ++i) {
    const SyntheticExample& t = real_truth[i];
    real[i].landmarks = Detect(t.landmarks);
    const NormalizedLandmarks error = real[i].landmarks - t.landmarks;
    const Eigen::Map<const Eigen::VectorXf> e(error.data(), 2 * kNumLandmarks);
    real[i].labelled = true;
    real[i].pitch_deg = t.pitch_deg;
    real[i].yaw_deg = t.yaw_deg;
    real[i].roll_deg = t.roll_deg;
    real[i].weights = (t.weights + fit_response * e).cwiseMax(0.f).cwiseMin(1.f);
  }
  RegressorOptions o = exact_;
  o.landmark_input_noise_iod = noise_iod_;
  o.stage3_steps = 600;
  o.real_label_weight = 50;
  // Spread after training at a real-row noise scale.
  const auto spread = [&](double real_scale) {
    o.real_landmark_input_noise_scale = real_scale;
    auto model = Regressor::Train(syn_e_, syn_, real_e, real, o);
    EXPECT_TRUE(model.ok()) << model.status();
    return model.ok() ? StillSpread(**model) : 0.0;
  };
  const double kept = spread(0), noised = spread(2);
  std::cout << "stage 3 on labels that follow the detector's noise: still-face spread " << kept
            << " with the real rows' landmarks as detected, " << noised << " with noise\n";
  // Measured: 0.0389 -> 0.0271 at scale 2 (0.0341 at scale 1; 0.0187 with no real frames).
  EXPECT_LT(noised, 0.8 * kept);
}

// A clip of a real domain (the synthetic embedding map shifted and mixed, as in
// PseudoLabelsOnRealFramesBridgeADomainGap): smooth pose and jaw curves over time, every
// tenth frame held out of training, the others pseudo-labelled with noise (frame numbers
// 0..99, so neighbours across a held-out frame are 2 apart).
class RealClipToy : public ::testing::Test {
 protected:
  static constexpr int kFrames = 100, kEvery = 10;
  void SetUp() override {
    problem_.Draw(1500, toy::Sampling(), &syn_e_, &syn_);
    const int dim = problem_.embedding_dim();
    Eigen::RowVectorXf offset(dim);
    for (int c = 0; c < dim; ++c) offset[c] = 0.5f * g_(rng_);
    std::vector<int> perm(dim);
    for (int c = 0; c < dim; ++c) perm[c] = c;
    std::shuffle(perm.begin(), perm.end(), rng_);
    std::vector<SyntheticExample> clip(kFrames);
    Embeddings clip_e(kFrames, dim);
    for (int t = 0; t < kFrames; ++t) {
      SyntheticExample& ex = clip[t];
      const double u = t / static_cast<double>(kFrames);
      ex.pitch_deg = 8 * std::sin(2 * M_PI * 1.3 * u);
      ex.yaw_deg = 35 * std::sin(2 * M_PI * 0.9 * u + 0.4);
      ex.roll_deg = 5 * std::sin(2 * M_PI * 0.7 * u);
      ex.weights = Eigen::VectorXf::Zero(kNumControls);
      ex.weights[JawControls()[3]] = static_cast<float>(0.5 + 0.45 * std::sin(2 * M_PI * 4.1 * u));
      ex.weights[5] = static_cast<float>(0.3 + 0.3 * std::sin(2 * M_PI * 2.3 * u + 1));
      ex.landmarks = problem_.Landmarks(ex);
      const Eigen::RowVectorXf e = problem_.Embed(ex);
      for (int c = 0; c < dim; ++c) clip_e(t, c) = 0.2f * e[c] + 0.8f * e[perm[c]] + offset[c];
    }
    all_e_ = clip_e;
    real_e_.resize(0, dim);
    for (int t = 0; t < kFrames; ++t) {
      if (t % kEvery == kEvery / 2) continue;  // held out, as the regress stage does
      RealExample r;
      r.landmarks = clip[t].landmarks;
      r.frame = t;
      r.labelled = true;
      r.pitch_deg = clip[t].pitch_deg + g_(rng_);
      r.yaw_deg = clip[t].yaw_deg + g_(rng_);
      r.roll_deg = clip[t].roll_deg + g_(rng_);
      r.weights = (clip[t].weights + 0.02f * Eigen::VectorXf::NullaryExpr(
                                                 kNumControls, [&] { return g_(rng_); }))
                      .cwiseMax(0.f)
                      .cwiseMin(1.f);
      real_e_.conservativeResize(real_e_.rows() + 1, dim);
      real_e_.row(real_e_.rows() - 1) = clip_e.row(t);
      real_.push_back(r);
    }
    options_ = SmallOptions();
    options_.stage3_steps = 600;
    options_.real_label_weight = 50;
    options_.standardize_real_separately = true;
  }

  toy::ToyProblem problem_;
  std::mt19937 rng_{5};
  std::normal_distribution<float> g_{0, 1};
  Embeddings syn_e_, real_e_, all_e_;
  std::vector<SyntheticExample> syn_;
  std::vector<RealExample> real_;
  RegressorOptions options_;
};

// Without neighbours (unknown frames, or gaps over real_interpolation_max_gap) the
// interpolation option changes nothing, bit for bit, and neither does a zero embedding
// noise: earlier models and figures are reproduced. With neighbours, or with noise, the
// model changes.
TEST_F(RealClipToy, TheGeneralisationOptionsChangeNothingWhenTheyHaveNothingToDo) {
  RegressorOptions o = options_;
  o.stage1_steps = 200;
  o.stage2_steps = 100;
  o.stage3_steps = 100;
  auto plain = Regressor::Train(syn_e_, syn_, real_e_, real_, o);
  std::vector<RealExample> unknown = real_;
  for (RealExample& r : unknown) r.frame = -1;
  o.real_interpolation_fraction = 0.5;
  auto no_frames = Regressor::Train(syn_e_, syn_, real_e_, unknown, o);
  std::vector<RealExample> apart = real_;
  for (size_t i = 0; i < apart.size(); ++i) apart[i].frame = static_cast<int>(3 * i);
  o.real_interpolation_max_gap = 2;
  auto far = Regressor::Train(syn_e_, syn_, real_e_, apart, o);
  auto near = Regressor::Train(syn_e_, syn_, real_e_, real_, o);
  o.real_interpolation_fraction = 0;
  o.real_embedding_noise = 0.5;
  auto noisy = Regressor::Train(syn_e_, syn_, real_e_, real_, o);
  ASSERT_TRUE(plain.ok() && no_frames.ok() && far.ok() && near.ok() && noisy.ok());
  const std::vector<Prediction> p0 = *(*plain)->Predict(all_e_);
  const std::vector<Prediction> p1 = *(*no_frames)->Predict(all_e_);
  const std::vector<Prediction> p2 = *(*far)->Predict(all_e_);
  const std::vector<Prediction> p3 = *(*near)->Predict(all_e_);
  const std::vector<Prediction> p4 = *(*noisy)->Predict(all_e_);
  double blended = 0, noised = 0;
  for (int t = 0; t < kFrames; ++t) {
    EXPECT_EQ(p0[t].weights, p1[t].weights) << t;
    EXPECT_EQ(p0[t].weights, p2[t].weights) << t;
    EXPECT_EQ(p0[t].yaw_deg, p1[t].yaw_deg) << t;
    blended += (p0[t].weights - p3[t].weights).cwiseAbs().sum();
    noised += (p0[t].weights - p4[t].weights).cwiseAbs().sum();
  }
  EXPECT_GT(blended, 0);
  EXPECT_GT(noised, 0);
}

TEST(RegressorOptionsTest, ValidateNamesTheBadField) {
  EXPECT_TRUE(RegressorOptions().Validate().ok());
  struct Case {
    void (*mutate)(RegressorOptions&);
    const char* message;
  };
  const Case cases[] = {
      {[](RegressorOptions& o) { o.pose_hidden = {64, 0}; }, "pose_hidden[1] = 0 must be >= 1"},
      {[](RegressorOptions& o) { o.landmark_hidden = {-3}; }, "landmark_hidden[0] = -3"},
      {[](RegressorOptions& o) { o.yaw_range_deg = 0; }, "yaw_range_deg = 0 must be in (0, 180]"},
      {[](RegressorOptions& o) { o.stage1_steps = 0; }, "stage1_steps = 0 must be >= 1"},
      {[](RegressorOptions& o) { o.stage3_steps = -1; }, "stage3_steps = -1 must be >= 0"},
      {[](RegressorOptions& o) { o.batch_size = 0; }, "batch_size = 0 must be >= 1"},
      {[](RegressorOptions& o) { o.learning_rate = 0; }, "learning_rate = 0 must be > 0"},
      {[](RegressorOptions& o) { o.stage3_learning_rate_scale = -1; },
       "stage3_learning_rate_scale = -1 must be > 0"},
      {[](RegressorOptions& o) { o.landmark_delta = -0.1; }, "landmark_delta = -0.1"},
      {[](RegressorOptions& o) { o.leaky_slope = 1; }, "leaky_slope = 1 must be in [0, 1)"},
      {[](RegressorOptions& o) { o.real_landmark_weight = -1; }, "real_landmark_weight = -1"},
      {[](RegressorOptions& o) { o.num_threads = -2; }, "num_threads = -2"},
      {[](RegressorOptions& o) { o.weight_output_margin = 0.6; },
       "weight_output_margin = 0.6 must be in [0, 0.5]"},
      {[](RegressorOptions& o) { o.weight_output_margin = -0.1; }, "weight_output_margin = -0.1"},
      {[](RegressorOptions& o) { o.real_landmark_input_noise_scale = -1; },
       "real_landmark_input_noise_scale = -1 must be >= 0"},
      {[](RegressorOptions& o) { o.shared_statistics_columns = -1; },
       "shared_statistics_columns = -1 must be >= 0"},
      {[](RegressorOptions& o) {
         o.shared_columns_of_landmarks = [](const std::vector<NormalizedLandmarks>& l)
             -> absl::StatusOr<Eigen::MatrixXf> { return Eigen::MatrixXf::Zero(l.size(), 1); };
       },
       "shared_columns_of_landmarks needs landmark_inputs and shared_statistics_columns > 0"},
      {[](RegressorOptions& o) { o.real_embedding_noise = -0.5; },
       "real_embedding_noise = -0.5 must be >= 0"},
      {[](RegressorOptions& o) { o.real_interpolation_fraction = 1.5; },
       "real_interpolation_fraction = 1.5 must be in [0, 1]"},
      {[](RegressorOptions& o) { o.real_interpolation_max_gap = 0; },
       "real_interpolation_max_gap = 0 must be >= 1"},
      {[](RegressorOptions& o) { o.landmark_input_noise_iod.assign(68, 0.01); },
       "landmark_input_noise_iod needs landmark_inputs"},
      {[](RegressorOptions& o) {
         o.landmark_inputs = true;
         o.landmark_input_noise_iod.assign(67, 0.01);
       },
       "landmark_input_noise_iod has 67 entries, expected 68"},
      {[](RegressorOptions& o) {
         o.landmark_inputs = true;
         o.landmark_input_noise_iod.assign(68, 0.01);
         o.landmark_input_noise_iod[5] = -1;
       },
       "landmark_input_noise_iod[5] = -1 must be in [0, 1]"},
  };
  for (const Case& c : cases) {
    RegressorOptions o;
    c.mutate(o);
    const absl::Status s = o.Validate();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.message;
    EXPECT_THAT(s.message(), HasSubstr(c.message));
  }
  RegressorOptions o;
  o.stage3_steps = 0;  // allowed: stages 1-2 only
  EXPECT_TRUE(o.Validate().ok());
}

}  // namespace
}  // namespace avatar::regress

// Segmentation objective: pose and weight gradients against central finite differences, the
// double-precision rig against rig::EvaluateRig, and bad targets.
#include "common/diffrender/seg_objective.h"

#include <cmath>
#include <random>

#include <opencv2/core.hpp>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "common/diffrender/test_scene.h"

namespace avatar::diffrender {
namespace {

using ::testing::HasSubstr;

constexpr double kGradRelTol = 0.03;  // |analytic - fd| <= tol * max(|analytic|, |fd|)
constexpr double kMaxRigDiffM = 1e-6;

class SegObjectiveTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto scene = testing::GetScene();
    ASSERT_TRUE(scene.ok()) << scene.status();
    scene_ = *scene;
    camera_ = testing::FaceCamera(64);
    SoftRasterOptions opt;
    opt.sigma_px = 0.7;
    auto obj = SegObjective::Create(scene_->rig, scene_->mesh, camera_, opt);
    ASSERT_TRUE(obj.ok()) << obj.status();
    obj_ = *std::move(obj);
    // Target: the hard renderer at another pose and expression, so residuals are non-zero.
    Eigen::VectorXf wt = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
    wt[rig::kJawOpen] = 0.5f;
    wt[rig::kMouthSmileLeft] = 0.6f;
    wt[rig::kEyeBlinkLeft] = 0.8f;
    auto target = testing::HardSegRender(*scene_, camera_, PoseFromDegrees(-3, 12, 2), wt, 2);
    ASSERT_TRUE(target.ok()) << target.status();
    ASSERT_TRUE(obj_->SetTarget(*target).ok());
  }
  const testing::Scene* scene_ = nullptr;
  render::Camera camera_;
  std::unique_ptr<SegObjective> obj_;
};

TEST_F(SegObjectiveTest, PoseAndWeightGradientsMatchFiniteDifferences) {
  const PoseParams pose = PoseFromDegrees(-1, 8, 0.5, Eigen::Vector3d(0.001, -0.002, 0.003));
  Eigen::VectorXf w = Eigen::VectorXf::Constant(rig::kNumArkitShapes, 0.f);
  w[rig::kJawOpen] = 0.3f;
  w[rig::kJawLeft] = 0.2f;
  w[rig::kMouthSmileLeft] = 0.3f;
  w[rig::kEyeBlinkLeft] = 0.4f;
  w[rig::kMouthClose] = 0.1f;
  w[rig::kMouthFunnel] = 0.2f;  // all checked weights inside (0, 1): no clamp in the stencil
  SegEvaluation ev;
  ASSERT_TRUE(obj_->Evaluate(pose, w, true, &ev).ok());
  EXPECT_GT(ev.loss, 0);
  for (int i = 0; i < 6; ++i) {
    // Small steps: the soft render has rare kinks (a back face turning front), so the
    // loss is only piecewise smooth in the pose.
    const double h = i < 3 ? 1e-6 : 1e-7;  // radians / metres
    PoseParams p = pose;
    SegEvaluation e;
    p[i] += h;
    ASSERT_TRUE(obj_->Evaluate(p, w, false, &e).ok());
    const double lp = e.loss;
    p[i] -= 2 * h;
    ASSERT_TRUE(obj_->Evaluate(p, w, false, &e).ok());
    const double fd = (lp - e.loss) / (2 * h);
    EXPECT_LE(std::abs(ev.grad_pose[i] - fd),
              kGradRelTol * std::max(std::abs(fd), std::abs(ev.grad_pose[i])))
        << "pose " << i << " analytic " << ev.grad_pose[i] << " fd " << fd;
    EXPECT_NE(fd, 0.0);
  }
  for (int k : {rig::kJawOpen, rig::kJawLeft, rig::kMouthClose, rig::kMouthSmileLeft,
                rig::kMouthFunnel, rig::kEyeBlinkLeft}) {
    constexpr float kStep = 2e-5f;  // small: see the pose steps above
    Eigen::VectorXf wp = w, wm = w;
    wp[k] += kStep;
    wm[k] -= kStep;
    SegEvaluation e;
    ASSERT_TRUE(obj_->Evaluate(pose, wp, false, &e).ok());
    const double lp = e.loss;
    ASSERT_TRUE(obj_->Evaluate(pose, wm, false, &e).ok());
    const double fd = (lp - e.loss) / (static_cast<double>(wp[k]) - wm[k]);
    EXPECT_LE(std::abs(ev.grad_weights[k] - fd),
              kGradRelTol * std::max(std::abs(fd), std::abs(ev.grad_weights[k])))
        << rig::ArkitShapeNames()[k] << " analytic " << ev.grad_weights[k] << " fd " << fd;
    EXPECT_NE(fd, 0.0) << rig::ArkitShapeNames()[k];
  }
}

// The rig part of the chain rule alone (no rendering kinks): L = <G, S(w)> for a fixed
// random G, every one of the 52 weights, jaw rotation and translation terms included.
TEST_F(SegObjectiveTest, WeightGradientMatchesShapeFiniteDifferences) {
  constexpr double kRigGradRelTol = 1e-3;
  std::mt19937 rng(11);
  std::normal_distribution<double> normal;
  Eigen::Matrix3Xd g(3, scene_->rig.num_vertices());
  for (int i = 0; i < g.size(); ++i) g.data()[i] = normal(rng);
  Eigen::VectorXf w = Eigen::VectorXf::Constant(rig::kNumArkitShapes, 0.3f);
  w[rig::kJawOpen] = 0.6f;
  Eigen::VectorXd grad;
  ASSERT_TRUE(obj_->WeightGradient(w, g, &grad).ok());
  Eigen::Matrix3Xd sp, sm;
  for (int k = 0; k < rig::kNumArkitShapes; ++k) {
    Eigen::VectorXf wp = w, wm = w;
    wp[k] += 1e-3f;
    wm[k] -= 1e-3f;
    ASSERT_TRUE(obj_->EvaluateShape(wp, &sp).ok());
    ASSERT_TRUE(obj_->EvaluateShape(wm, &sm).ok());
    const double fd = g.cwiseProduct(sp - sm).sum() / (static_cast<double>(wp[k]) - wm[k]);
    EXPECT_LE(std::abs(grad[k] - fd), kRigGradRelTol * std::max(std::abs(fd), 1e-3))
        << rig::ArkitShapeNames()[k] << " analytic " << grad[k] << " fd " << fd;
  }
}

TEST_F(SegObjectiveTest, DoubleRigMatchesRig) {
  Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  w[rig::kJawOpen] = 0.7f;
  w[rig::kJawRight] = 0.4f;
  w[rig::kJawForward] = 0.5f;
  w[rig::kMouthPucker] = 0.6f;
  Eigen::Matrix3Xf ref;
  ASSERT_TRUE(rig::EvaluateRig(scene_->rig, w, &ref).ok());
  Eigen::Matrix3Xd shape;
  ASSERT_TRUE(obj_->EvaluateShape(w, &shape).ok());
  EXPECT_LT((shape - ref.cast<double>()).cwiseAbs().maxCoeff(), kMaxRigDiffM);
}

// The landmark term alone (smooth, so tight tolerances): the gradient with the anchor minus
// the gradient without it, against central differences of SegEvaluation::landmark_loss, with
// head-frame offsets linear in jawOpen (a marker calibration) and per-marker weights (the
// detector's noise) included.
TEST_F(SegObjectiveTest, LandmarkAnchorGradientsMatchFiniteDifferences) {
  constexpr double kLandmarkGradRelTol = 1e-4;
  const PoseParams pose = PoseFromDegrees(-2, 10, 1, Eigen::Vector3d(0.002, -0.001, 0.004));
  Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  w[rig::kJawOpen] = 0.35f;
  w[rig::kJawLeft] = 0.15f;
  w[rig::kMouthSmileLeft] = 0.25f;
  w[rig::kMouthClose] = 0.1f;
  LandmarkAnchor anchor;
  std::mt19937 rng(5);
  std::normal_distribution<double> normal;
  for (const head::SurfacePoint& sp : head::FrontalLandmarks68()) {
    anchor.markers.push_back(sp);
    // Targets a few pixels off the plain markers' projections, so residuals are non-zero.
    anchor.target_px.push_back(Eigen::Vector2d(32 + 6 * normal(rng), 32 + 6 * normal(rng)));
    anchor.offset_constant.push_back(0.002 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
    anchor.offset_per_jaw_open.push_back(0.004 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
    anchor.marker_weight.push_back(0.2 + 2.8 * std::uniform_real_distribution<double>()(rng));
  }
  anchor.scale_px = 20;
  anchor.weight = 3;

  SegEvaluation plain, anchored;
  ASSERT_TRUE(obj_->Evaluate(pose, w, true, &plain).ok());
  ASSERT_TRUE(obj_->SetLandmarkAnchor(anchor).ok());
  ASSERT_TRUE(obj_->Evaluate(pose, w, true, &anchored).ok());
  EXPECT_EQ(plain.landmark_loss, 0);
  EXPECT_GT(anchored.landmark_loss, 0);
  EXPECT_NEAR(anchored.loss, plain.loss + anchored.landmark_loss, 1e-12);
  auto landmark_loss = [&](const PoseParams& p, const Eigen::VectorXf& wk) {
    SegEvaluation e;
    EXPECT_TRUE(obj_->Evaluate(p, wk, false, &e).ok());
    return e.landmark_loss;
  };
  for (int i = 0; i < 6; ++i) {
    const double h = i < 3 ? 1e-5 : 1e-6;
    PoseParams pp = pose, pm = pose;
    pp[i] += h;
    pm[i] -= h;
    const double fd = (landmark_loss(pp, w) - landmark_loss(pm, w)) / (2 * h);
    const double analytic = anchored.grad_pose[i] - plain.grad_pose[i];
    EXPECT_LE(std::abs(analytic - fd), kLandmarkGradRelTol * std::max(std::abs(fd), 1e-3))
        << "pose " << i << " analytic " << analytic << " fd " << fd;
    EXPECT_NE(fd, 0.0);
  }
  for (int k : {rig::kJawOpen, rig::kJawLeft, rig::kMouthClose, rig::kMouthSmileLeft,
                rig::kMouthFunnel, rig::kMouthRollLower}) {
    Eigen::VectorXf wp = w, wm = w;
    wp[k] += 1e-3f;
    wm[k] = std::max(0.f, wm[k] - 1e-3f);  // one-sided at 0, as the clamped rig
    const double fd =
        (landmark_loss(pose, wp) - landmark_loss(pose, wm)) / (static_cast<double>(wp[k]) - wm[k]);
    const double analytic = anchored.grad_weights[k] - plain.grad_weights[k];
    EXPECT_LE(std::abs(analytic - fd), 1e-3 * std::max(std::abs(fd), 1e-3))
        << rig::ArkitShapeNames()[k] << " analytic " << analytic << " fd " << fd;
  }
  // The marker weights scale each squared miss by their square: all ones is the unweighted
  // term, and doubling one marker's weight adds three times its unweighted share.
  LandmarkAnchor ones = anchor, none = anchor;
  ones.marker_weight.assign(anchor.markers.size(), 1.0);
  none.marker_weight.clear();
  SegEvaluation e_ones, e_none, e_doubled;
  ASSERT_TRUE(obj_->SetLandmarkAnchor(ones).ok());
  ASSERT_TRUE(obj_->Evaluate(pose, w, false, &e_ones).ok());
  ASSERT_TRUE(obj_->SetLandmarkAnchor(none).ok());
  ASSERT_TRUE(obj_->Evaluate(pose, w, false, &e_none).ok());
  EXPECT_DOUBLE_EQ(e_ones.landmark_loss, e_none.landmark_loss);
  EXPECT_NE(e_none.landmark_loss, anchored.landmark_loss);
  LandmarkAnchor one_marker = none;
  one_marker.markers.resize(1);
  one_marker.target_px.resize(1);
  one_marker.offset_constant.resize(1);
  one_marker.offset_per_jaw_open.resize(1);
  SegEvaluation e_one;
  ASSERT_TRUE(obj_->SetLandmarkAnchor(one_marker).ok());
  ASSERT_TRUE(obj_->Evaluate(pose, w, false, &e_one).ok());
  ones.marker_weight[0] = 2.0;
  ASSERT_TRUE(obj_->SetLandmarkAnchor(ones).ok());
  ASSERT_TRUE(obj_->Evaluate(pose, w, false, &e_doubled).ok());
  // e_one is normalised by 1 marker, the others by all of them.
  const double share = e_one.landmark_loss / static_cast<double>(anchor.markers.size());
  EXPECT_GT(share, 0);
  EXPECT_NEAR(e_doubled.landmark_loss, e_none.landmark_loss + 3 * share,
              1e-9 * e_none.landmark_loss);
  // The priors add weight / K * (sum_j prior_j w_j^2 + 2 l1 sum_j w_j) to the landmark term
  // and their derivatives to its gradient; the pose gradient is unchanged.
  LandmarkAnchor with_prior = anchor;
  with_prior.prior = Eigen::VectorXd::Constant(rig::kNumArkitShapes, 0.01);
  with_prior.prior[rig::kJawOpen] = 0.002;
  with_prior.l1_prior = 0.003;
  SegEvaluation e_prior;
  ASSERT_TRUE(obj_->SetLandmarkAnchor(with_prior).ok());
  ASSERT_TRUE(obj_->Evaluate(pose, w, true, &e_prior).ok());
  const double c_prior = anchor.weight / static_cast<double>(anchor.markers.size());
  const Eigen::VectorXd wd = w.cast<double>();
  EXPECT_NEAR(e_prior.landmark_loss - anchored.landmark_loss,
              c_prior * (wd.cwiseAbs2().dot(with_prior.prior) + 2 * 0.003 * wd.sum()), 1e-12);
  for (int k : {rig::kJawOpen, rig::kMouthSmileLeft, rig::kEyeBlinkLeft}) {
    EXPECT_NEAR(e_prior.grad_weights[k] - anchored.grad_weights[k],
                c_prior * (2 * with_prior.prior[k] * wd[k] + 2 * 0.003), 1e-9)
        << rig::ArkitShapeNames()[k];
  }
  EXPECT_LE((e_prior.grad_pose - anchored.grad_pose).cwiseAbs().maxCoeff(), 1e-12);
  // Weight 0 removes the term.
  anchor.weight = 0;
  ASSERT_TRUE(obj_->SetLandmarkAnchor(anchor).ok());
  SegEvaluation off;
  ASSERT_TRUE(obj_->Evaluate(pose, w, false, &off).ok());
  EXPECT_EQ(off.landmark_loss, 0);
  EXPECT_DOUBLE_EQ(off.loss, plain.loss);
}

TEST_F(SegObjectiveTest, LandmarkAnchorBadInput) {
  LandmarkAnchor a;
  a.markers.assign(3, head::SurfacePoint{});
  a.target_px.assign(2, Eigen::Vector2d::Zero());
  a.weight = 1;
  absl::Status s = obj_->SetLandmarkAnchor(a);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("3 markers need as many targets (got 2)"));
  a.target_px.assign(3, Eigen::Vector2d::Zero());
  a.markers[1].vertex[2] = scene_->rig.num_vertices();
  s = obj_->SetLandmarkAnchor(a);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("marker 1 has vertex"));
  a.markers[1].vertex[2] = 0;
  a.offset_constant.assign(3, Eigen::Vector3d::Zero());
  a.offset_constant[2].x() = std::nan("");
  s = obj_->SetLandmarkAnchor(a);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("marker 2 has a non-finite"));
  a.offset_constant.clear();
  a.scale_px = 0;
  EXPECT_THAT(obj_->SetLandmarkAnchor(a).message(), HasSubstr("scale_px"));
  a.scale_px = 1;
  a.weight = -1;
  EXPECT_THAT(obj_->SetLandmarkAnchor(a).message(), HasSubstr("weight"));
  a.weight = 1;
  a.prior = Eigen::VectorXd::Constant(3, 0.01);
  EXPECT_THAT(obj_->SetLandmarkAnchor(a).message(), HasSubstr("prior needs 52 entries or none (got 3)"));
  a.prior = Eigen::VectorXd::Constant(rig::kNumArkitShapes, 0.01);
  a.prior[7] = -0.1;
  EXPECT_THAT(obj_->SetLandmarkAnchor(a).message(), HasSubstr("prior must be finite"));
  a.prior.resize(0);
  a.l1_prior = -1;
  EXPECT_THAT(obj_->SetLandmarkAnchor(a).message(), HasSubstr("l1_prior"));
  a.l1_prior = 0;
  a.marker_weight = {1.0, 2.0};
  EXPECT_THAT(obj_->SetLandmarkAnchor(a).message(), HasSubstr("marker weights (got 2)"));
  a.marker_weight = {1.0, -0.5, 2.0};
  EXPECT_THAT(obj_->SetLandmarkAnchor(a).message(), HasSubstr("marker_weight[1]"));
  a.marker_weight = {1.0, 0.0, 2.0};
  EXPECT_TRUE(obj_->SetLandmarkAnchor(a).ok());
}

TEST_F(SegObjectiveTest, BadInput) {
  render::ImageF empty;
  absl::Status s = obj_->SetTarget(empty);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("empty"));

  render::ImageF small(32, 64, 3);
  s = obj_->SetTarget(small);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("must be 64x64x3"));

  render::ImageF nan(64, 64, 3);
  nan.data[100] = std::nanf("");
  s = obj_->SetTarget(nan);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("non-finite"));

  render::ImageF ok(64, 64, 3), zero_mask(64, 64, 1, 0.f);
  s = obj_->SetTarget(ok, &zero_mask);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("all zero"));

  SegEvaluation ev;
  Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  w[3] = std::numeric_limits<float>::infinity();
  s = obj_->Evaluate(PoseParams::Zero(), w, true, &ev);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("NaN or infinity"));
  s = obj_->Evaluate(PoseParams::Zero(), Eigen::VectorXf::Zero(5), true, &ev);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("52 rows"));

  auto bad_type = ImageFromBgr(cv::Mat(8, 8, CV_8UC1, cv::Scalar(0)));
  EXPECT_EQ(bad_type.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad_type.status().message(), HasSubstr("CV_8UC3"));
  cv::Mat f(4, 4, CV_32FC3, cv::Scalar(0.5, 0.5, 0.5));
  f.at<cv::Vec3f>(2, 1)[0] = std::nanf("");
  auto bad_float = ImageFromBgr(f);
  EXPECT_EQ(bad_float.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad_float.status().message(), HasSubstr("non-finite value at pixel (1, 2)"));
  auto bgr = ImageFromBgr(cv::Mat(2, 2, CV_8UC3, cv::Scalar(255, 0, 51)));
  ASSERT_TRUE(bgr.ok());
  EXPECT_FLOAT_EQ(bgr->at(1, 1)[0], 0.2f);  // R from the third BGR channel
  EXPECT_FLOAT_EQ(bgr->at(1, 1)[2], 1.0f);
}

}  // namespace
}  // namespace avatar::diffrender

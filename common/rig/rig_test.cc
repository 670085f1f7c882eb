#include "common/rig/rig.h"

#include <cmath>
#include <random>
#include <set>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/head/face_topology.h"
#include "common/head/template_head.h"

namespace avatar::rig {
namespace {

using head::Part;
using head::Region;
using ::testing::HasSubstr;
namespace topo = head::topo;

constexpr float kMovedM = 1e-6f;          // a vertex "moves" when it shifts more than this
constexpr float kMinShapeMotionM = 5e-4f;  // every shape moves something at least 0.5 mm
constexpr float kMirrorTolM = 2e-5f;
constexpr float kBatchTolM = 1e-6f;

struct Fixture {
  head::HeadMesh mesh;
  Rig rig;
};
const Fixture& F() {
  static const Fixture* f = [] {
    auto mesh = head::LoadTemplateHead();
    EXPECT_TRUE(mesh.ok()) << mesh.status();
    auto rig = BuildArkitRig(*mesh);
    EXPECT_TRUE(rig.ok()) << rig.status();
    return new Fixture{std::move(mesh).value(), std::move(rig).value()};
  }();
  return *f;
}

Eigen::VectorXf One(int shape, float w = 1.f) {
  Eigen::VectorXf v = Eigen::VectorXf::Zero(kNumArkitShapes);
  v[shape] = w;
  return v;
}

Eigen::Matrix3Xf Eval(const Eigen::VectorXf& w) {
  Eigen::Matrix3Xf out;
  const absl::Status s = EvaluateRig(F().rig, w, &out);
  EXPECT_TRUE(s.ok()) << s;
  return out;
}

TEST(ArkitTest, NamesAreArkitsInCanonicalOrder) {
  const auto& names = ArkitShapeNames();
  std::set<std::string> unique(names.begin(), names.end());
  EXPECT_EQ(unique.size(), 52u);
  EXPECT_STREQ(names[0], "eyeBlinkLeft");
  EXPECT_STREQ(names[17], "jawOpen");
  EXPECT_STREQ(names[23], "mouthSmileLeft");
  EXPECT_STREQ(names[43], "browInnerUp");
  EXPECT_STREQ(names[51], "tongueOut");
  EXPECT_EQ(*ArkitShapeIndex("cheekPuff"), kCheekPuff);
  auto bad = ArkitShapeIndex("JawOpen");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(bad.status().message(), HasSubstr("not an ARKit blendshape"));
}

TEST(ArkitTest, ParsesWeightSpecs) {
  auto w = ParseArkitWeights("jawOpen=0.5, eyeBlinkLeft ,mouthSmileRight=0.25");
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_FLOAT_EQ((*w)[kJawOpen], 0.5f);
  EXPECT_FLOAT_EQ((*w)[kEyeBlinkLeft], 1.f);
  EXPECT_FLOAT_EQ((*w)[kMouthSmileRight], 0.25f);
  EXPECT_FLOAT_EQ(w->sum(), 1.75f);
  EXPECT_TRUE(ParseArkitWeights("").ok());
  auto bad = ParseArkitWeights("jawOpen=2");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("[0, 1]"));
  bad = ParseArkitWeights("smile=1");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("not an ARKit blendshape"));
  bad = ParseArkitWeights("jawOpen=abc");
  EXPECT_THAT(bad.status().message(), HasSubstr("bad weight"));
}

TEST(ArkitTest, MirrorPairs) {
  EXPECT_EQ(MirrorShape(kEyeBlinkLeft), kEyeBlinkRight);
  EXPECT_EQ(MirrorShape(kMouthLeft), kMouthRight);
  EXPECT_EQ(MirrorShape(kJawRight), kJawLeft);
  EXPECT_EQ(MirrorShape(kJawOpen), kJawOpen);
  EXPECT_EQ(MirrorShape(kBrowInnerUp), kBrowInnerUp);
  for (int s = 0; s < kNumArkitShapes; ++s) EXPECT_EQ(MirrorShape(MirrorShape(s)), s);
}

TEST(RigTest, ZeroWeightsGiveTheNeutralExactly) {
  const Eigen::Matrix3Xf s = Eval(Eigen::VectorXf::Zero(kNumArkitShapes));
  EXPECT_EQ((s - F().rig.neutral).cwiseAbs().maxCoeff(), 0.f);
}

TEST(RigTest, WeightsClampToUnitInterval) {
  for (int shape : {kJawOpen, kMouthSmileLeft, kEyeBlinkRight}) {
    EXPECT_EQ((Eval(One(shape, 1.7f)) - Eval(One(shape, 1.f))).cwiseAbs().maxCoeff(), 0.f);
    EXPECT_EQ((Eval(One(shape, -0.4f)) - F().rig.neutral).cwiseAbs().maxCoeff(), 0.f);
  }
}

TEST(RigTest, BadWeightsAreRejected) {
  Eigen::Matrix3Xf out;
  absl::Status s = EvaluateRig(F().rig, Eigen::VectorXf::Zero(51), &out);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("52"));
  Eigen::VectorXf w = Eigen::VectorXf::Zero(kNumArkitShapes);
  w[3] = std::nanf("");
  s = EvaluateRig(F().rig, w, &out);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("NaN"));
}

// Regions a shape family must never move (checked on every vertex it displaces).
std::set<Region> Forbidden(const std::string& name) {
  const std::set<Region> eyes_brows = {Region::kEyeLeft, Region::kEyeRight, Region::kBrowLeft,
                                       Region::kBrowRight, Region::kUpperLidLeft,
                                       Region::kUpperLidRight, Region::kForehead};
  std::set<Region> f = {Region::kScalp};
  auto add = [&](std::initializer_list<Region> rs) { f.insert(rs.begin(), rs.end()); };
  if (name.rfind("eye", 0) == 0 || name.rfind("brow", 0) == 0) {
    add({Region::kUpperLip, Region::kLowerLip, Region::kMouthInterior, Region::kChin,
         Region::kNose, Region::kNeck});
  } else if (name.rfind("mouth", 0) == 0 || name.rfind("jaw", 0) == 0) {
    f.insert(eyes_brows.begin(), eyes_brows.end());
    if (name.rfind("mouth", 0) == 0) add({Region::kNeck});
  } else if (name.rfind("cheek", 0) == 0) {
    f.insert(eyes_brows.begin(), eyes_brows.end());
    add({Region::kUpperLip, Region::kLowerLip, Region::kNeck});
  } else if (name.rfind("nose", 0) == 0) {
    f.insert(eyes_brows.begin(), eyes_brows.end());
    add({Region::kLowerLip, Region::kChin, Region::kNeck});
  }
  return f;
}

TEST(RigTest, EachShapeMovesOnlyItsRegion) {
  const auto& m = F().mesh;
  for (int s = 0; s < kNumArkitShapes; ++s) {
    const std::string name = ArkitShapeNames()[s];
    const Eigen::Matrix3Xf d = Eval(One(s)) - F().rig.neutral;
    const Eigen::VectorXf moved = d.colwise().norm();
    EXPECT_GT(moved.maxCoeff(), kMinShapeMotionM) << name;
    const std::set<Region> forbidden = Forbidden(name);
    const bool left = name.find("Left") != std::string::npos;
    const bool right = name.find("Right") != std::string::npos;
    for (int v = 0; v < m.num_vertices(); ++v) {
      if (moved[v] <= kMovedM) continue;
      if (name == "tongueOut") {
        ASSERT_EQ(m.vertex_part[v], Part::kTongue) << name << " moved vertex " << v;
        continue;
      }
      if (m.vertex_part[v] == Part::kTongue) {
        ASSERT_EQ(name.rfind("jaw", 0), 0u) << name << " moved the tongue";  // it rides the jaw
        continue;
      }
      ASSERT_FALSE(forbidden.count(m.vertex_region[v]))
          << name << " moved vertex " << v << " in " << head::RegionName(m.vertex_region[v]);
      // Lateral shapes stay on their side (mouthLeft/Right and jawLeft/Right shift the whole
      // mouth or jaw sideways, so they are exempt).
      if (name != "mouthLeft" && name != "mouthRight" && name != "jawLeft" && name != "jawRight") {
        if (left) {
          ASSERT_GT(m.positions(0, v), -0.004f) << name << " vertex " << v << " moved " << moved[v];
        }
        if (right) {
          ASSERT_LT(m.positions(0, v), 0.004f) << name << " vertex " << v << " moved " << moved[v];
        }
      }
    }
  }
}

TEST(RigTest, MirroredWeightsGiveMirroredGeometry) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  const auto& m = F().mesh;
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXf w(kNumArkitShapes), wm(kNumArkitShapes);
    for (int s = 0; s < kNumArkitShapes; ++s) w[s] = u(rng) < 0.3f ? u(rng) : 0.f;
    for (int s = 0; s < kNumArkitShapes; ++s) wm[MirrorShape(s)] = w[s];
    const Eigen::Matrix3Xf a = Eval(w), b = Eval(wm);
    for (int v = 0; v < m.num_vertices(); ++v) {
      const int mv = m.mirror[v];
      ASSERT_NEAR(b(0, v), -a(0, mv), kMirrorTolM) << v;
      ASSERT_NEAR(b(1, v), a(1, mv), kMirrorTolM) << v;
      ASSERT_NEAR(b(2, v), a(2, mv), kMirrorTolM) << v;
    }
  }
}

TEST(RigTest, SeamDuplicatesStayTogether) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  Eigen::VectorXf w(kNumArkitShapes);
  for (int s = 0; s < kNumArkitShapes; ++s) w[s] = u(rng);
  const Eigen::Matrix3Xf p = Eval(w);
  const auto& m = F().mesh;
  for (int v = 0; v < m.num_vertices(); ++v) {
    ASSERT_EQ((p.col(v) - p.col(m.weld[v])).norm(), 0.f) << v;
  }
}

TEST(RigTest, JawOpenOpensTheMouthAndRotatesAboutThePivot) {
  const Eigen::Matrix3Xf& n = F().rig.neutral;
  auto gap = [](const Eigen::Matrix3Xf& p) {
    return p(1, topo::kUpperLipInner) - p(1, topo::kLowerLipInner);
  };
  const Eigen::Matrix3Xf half = Eval(One(kJawOpen, 0.5f)), full = Eval(One(kJawOpen));
  EXPECT_GT(gap(half), gap(n) + 0.008f);
  EXPECT_GT(gap(full), gap(half) + 0.008f);
  EXPECT_LT(full(1, topo::kChin), n(1, topo::kChin) - 0.015f);
  // Upper face, back of the head and the neck's bottom stay.
  EXPECT_EQ((full.col(topo::kUpperLipInner) - n.col(topo::kUpperLipInner)).norm(), 0.f);
  EXPECT_EQ((full.col(topo::kNoseTip) - n.col(topo::kNoseTip)).norm(), 0.f);
  int lowest = 0;
  n.row(1).minCoeff(&lowest);
  EXPECT_EQ((full.col(lowest) - n.col(lowest)).norm(), 0.f);
  // Chin (M = 1) keeps its distance to the pivot: a rotation.
  const Eigen::Vector3f c = F().rig.jaw_pivot_head;
  EXPECT_NEAR((full.col(topo::kChin) - c).norm(), (n.col(topo::kChin) - c).norm(), 1e-6);
}

TEST(RigTest, JawSidewaysAndForward) {
  const Eigen::Matrix3Xf& n = F().rig.neutral;
  EXPECT_GT(Eval(One(kJawLeft))(0, topo::kChin), n(0, topo::kChin) + 0.006f);
  EXPECT_LT(Eval(One(kJawRight))(0, topo::kChin), n(0, topo::kChin) - 0.006f);
  EXPECT_GT(Eval(One(kJawForward))(2, topo::kChin), n(2, topo::kChin) + 0.006f);
}

TEST(RigTest, BlinkClosesTheEyelidGap) {
  const Eigen::Matrix3Xf& n = F().rig.neutral;
  const Eigen::Matrix3Xf b = Eval(One(kEyeBlinkLeft));
  auto gap = [](const Eigen::Matrix3Xf& p, int u, int l) { return (p.col(u) - p.col(l)).norm(); };
  EXPECT_GT(gap(n, topo::kEyeLeftUpperMid, topo::kEyeLeftLowerMid), 0.005f);
  EXPECT_LT(gap(b, topo::kEyeLeftUpperMid, topo::kEyeLeftLowerMid), 1e-4f);
  EXPECT_EQ(gap(b, topo::kEyeRightUpperMid, topo::kEyeRightLowerMid),
            gap(n, topo::kEyeRightUpperMid, topo::kEyeRightLowerMid));
  const Eigen::Matrix3Xf wide = Eval(One(kEyeWideLeft));
  EXPECT_GT(gap(wide, topo::kEyeLeftUpperMid, topo::kEyeLeftLowerMid),
            gap(n, topo::kEyeLeftUpperMid, topo::kEyeLeftLowerMid) + 0.002f);
}

TEST(RigTest, ExpressionShapesMoveTheirFeatureTheRightWay) {
  const Eigen::Matrix3Xf& n = F().rig.neutral;
  const int corner_l = topo::kMouthCornerLeft, corner_r = topo::kMouthCornerRight;
  const Eigen::Matrix3Xf smile = Eval(One(kMouthSmileLeft));
  EXPECT_GT(smile(1, corner_l), n(1, corner_l) + 0.004f);
  EXPECT_EQ(smile(1, corner_r), n(1, corner_r));
  EXPECT_LT(Eval(One(kMouthFrownRight))(1, corner_r), n(1, corner_r) - 0.003f);
  const Eigen::Matrix3Xf pucker = Eval(One(kMouthPucker));
  EXPECT_LT(pucker(0, corner_l) - pucker(0, corner_r), n(0, corner_l) - n(0, corner_r) - 0.01f);
  const Eigen::Matrix3Xf brow = Eval(One(kBrowInnerUp));
  EXPECT_GT(brow(1, 107), n(1, 107) + 0.004f);
  EXPECT_NEAR(brow(1, 107) - n(1, 107), brow(1, 336) - n(1, 336), 1e-6);
  EXPECT_LT(Eval(One(kBrowDownLeft))(1, 334), n(1, 334) - 0.003f);
  const Eigen::Matrix3Xf tongue = Eval(One(kTongueOut));
  EXPECT_GT(tongue.row(2).maxCoeff(), n(2, topo::kLowerLipInner));  // tongue past the lips
  const Eigen::Matrix3Xf puff = Eval(One(kCheekPuff)) - n;
  EXPECT_GT(puff.row(0).maxCoeff(), 0.004f);  // left cheek out toward +X
  EXPECT_LT(puff.row(0).minCoeff(), -0.004f);  // right cheek toward -X
}

TEST(RigTest, BatchMatchesSingleEvaluations) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-0.2f, 1.2f);
  Eigen::MatrixXf w(kNumArkitShapes, 6);
  for (int i = 0; i < w.size(); ++i) w.data()[i] = u(rng);
  Eigen::MatrixXf batch;
  ASSERT_TRUE(EvaluateRigBatch(F().rig, w, &batch).ok());
  ASSERT_EQ(batch.rows(), 3 * F().rig.num_vertices());
  ASSERT_EQ(batch.cols(), 6);
  for (int b = 0; b < 6; ++b) {
    const Eigen::Matrix3Xf single = Eval(w.col(b));
    const Eigen::Map<const Eigen::Matrix3Xf> col(batch.col(b).data(), 3, F().rig.num_vertices());
    EXPECT_LT((single - col).cwiseAbs().maxCoeff(), kBatchTolM) << b;
  }
}

TEST(RigTest, PosedAppliesTheRigidHeadPose) {
  const Eigen::Isometry3f pose = HeadPoseFromEuler(0, 90, 0, Eigen::Vector3f(0, 0, -1));
  Eigen::Matrix3Xf out;
  ASSERT_TRUE(EvaluatePosed(F().rig, One(kJawOpen), pose, &out).ok());
  const Eigen::Matrix3Xf s = Eval(One(kJawOpen));
  // Yaw 90: the nose (+Z) turns toward +X.
  EXPECT_NEAR(out(0, topo::kNoseTip), s(2, topo::kNoseTip), 1e-6);
  EXPECT_NEAR(out(2, topo::kNoseTip), -s(0, topo::kNoseTip) - 1.f, 1e-6);
}

TEST(RigTest, JawWeightsAreValid) {
  const auto& r = F().rig;
  EXPECT_GE(r.jaw_weight.minCoeff(), 0.f);
  EXPECT_LE(r.jaw_weight.maxCoeff(), 1.f);
  EXPECT_EQ(r.jaw_weight[topo::kChin], 1.f);
  EXPECT_EQ(r.jaw_weight[topo::kNoseTip], 0.f);
  EXPECT_EQ(r.jaw_weight[topo::kForeheadTop], 0.f);
}

TEST(RigTest, BadInputsToBuild) {
  head::HeadMesh empty;
  auto rig = BuildArkitRig(empty);
  EXPECT_EQ(rig.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(rig.status().message(), HasSubstr("labelled template head"));
  RigOptions bad;
  bad.jaw_open_deg = 90;
  rig = BuildArkitRig(F().mesh, bad);
  EXPECT_EQ(rig.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(rig.status().message(), HasSubstr("jaw_open_deg"));
}

}  // namespace
}  // namespace avatar::rig

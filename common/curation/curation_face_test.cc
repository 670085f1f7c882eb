// The tree on real analysed frames: one person's GRID clip is indexed; another person's
// frame and a synthetic "render" (features from known geometry) query it.
#include <cmath>

#include "common/curation/hierarchical_tree.h"
#include "common/curation/turntable_match.h"
#include "common/face/analyze_file.h"
#include "common/face/features.h"
#include "gtest/gtest.h"

namespace avatar::curation {
namespace {

// GRID speakers face the camera: matches of a near-frontal query stay near frontal.
constexpr double kMaxMatchPoseDiffDeg = 10.0;

TEST(CurationOnRealFramesTest, OtherPersonAndRenderQueryARealTree) {
  face::AnalyzeOptions o;
  absl::StatusOr<std::vector<face::FrameAnalysis>> a = face::AnalyzeFile("tests/data/grid/bbaf2n.mpg", o);
  absl::StatusOr<std::vector<face::FrameAnalysis>> b = face::AnalyzeFile("tests/data/grid/brbk7n.mpg", o);
  ASSERT_TRUE(a.ok() && b.ok());
  TreeInput in;
  in.level_names = {"pose", "lighting", "expression"};
  for (const face::FrameAnalysis& f : *a) {
    if (f.dropped != face::DropReason::kNone) continue;
    ASSERT_TRUE(in.Add("bbaf2n/" + std::to_string(f.frame_index), face::TreeLevels(f.features)).ok());
  }
  ASSERT_GE(in.ids.size(), 70u);
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(in, TreeOptions{});
  ASSERT_TRUE(tree.ok()) << tree.status();

  auto check = [&](const std::vector<Eigen::VectorXf>& q, const char* what) {
    QueryOptions opt;
    opt.counts = {2, 3, 2};
    absl::StatusOr<std::vector<QueryMatch>> m = tree->Query(q, opt);
    ASSERT_TRUE(m.ok()) << m.status();
    ASSERT_FALSE(m->empty()) << what;
    for (const QueryMatch& x : *m) {
      const Eigen::Vector2f p = tree->level_features(0).col(x.item);
      EXPECT_LT((p - q[0]).norm(), kMaxMatchPoseDiffDeg) << what << " matched " << tree->ids()[x.item];
    }
  };
  // Another person's frame.
  const face::FrameAnalysis& other = (*b)[20];
  ASSERT_EQ(other.dropped, face::DropReason::kNone);
  check(face::TreeLevels(other.features), "brbk7n frame 20");
  // A synthetic render at a known near-frontal pose: features from projected markers.
  const face::FaceTemplate t = face::StandInFaceTemplate();
  face::PinholeView view;
  view.pitch_deg = 2;
  view.yaw_deg = -3;
  absl::StatusOr<face::FaceFeatures> render = face::FeaturesFromKnownGeometry(
      cv::Mat(), face::ProjectPinhole(t.markers_head, view), view.pitch_deg, view.yaw_deg, t);
  ASSERT_TRUE(render.ok());
  std::vector<Eigen::VectorXf> rq = face::TreeLevels(*render);
  rq[1] = Eigen::VectorXf();  // a render has no real lighting: take every lighting cluster
  check(rq, "render");
  // Turntable matching on this small tree: everything it has, flagged below target.
  absl::StatusOr<TurntableResult> tt = MatchTurntable(*tree, {rq});
  ASSERT_TRUE(tt.ok()) << tt.status();
  EXPECT_TRUE(tt->below_target);
  EXPECT_GT(tt->matches.size(), 0u);
}

}  // namespace
}  // namespace avatar::curation

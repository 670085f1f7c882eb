// Hierarchical tree: k-means edge cases, retrieval on a synthetic set with known poses,
// lighting variety, turntable matching, and the versioned storage format.
#include <cmath>
#include <random>
#include <set>

#include "common/curation/hierarchical_tree.h"
#include "common/curation/kmeans.h"
#include "common/curation/tree_io.h"
#include "common/curation/turntable_match.h"
#include "common/objstore/memory_object_store.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace avatar::curation {
namespace {

constexpr double kMaxMeanMatchPoseErrorDeg = 7.0;  // issue #3 retrieval check

// A synthetic data set with known poses: pitch in [-20, 20], yaw in [-60, 60] (deg),
// lighting = one of 3 illuminants (36-d) + noise, expression = one of 5 shapes (84-d) + noise.
struct Synthetic {
  TreeInput input;
  std::vector<Eigen::Vector2f> pose;
  std::vector<int> expression_id;
  std::vector<Eigen::VectorXf> expression_protos;
};

Synthetic MakeSynthetic(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> pitch(-20, 20), yaw(-60, 60), u(0, 1);
  std::normal_distribution<float> noise(0, 1);
  Synthetic s;
  std::vector<Eigen::VectorXf> lights(3, Eigen::VectorXf(36));
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 36; ++j) lights[k][j] = 0.2f + 0.3f * k + 0.05f * u(rng);
  for (int k = 0; k < 5; ++k) {
    Eigen::VectorXf e(84);
    for (int j = 0; j < 84; ++j) e[j] = 2.0f * noise(rng);
    s.expression_protos.push_back(e);
  }
  s.input.level_names = {"pose", "lighting", "expression"};
  for (int i = 0; i < n; ++i) {
    Eigen::Vector2f p(pitch(rng), yaw(rng));
    Eigen::VectorXf l = lights[i % 3];
    for (int j = 0; j < 36; ++j) l[j] += 0.02f * noise(rng);
    const int e_id = static_cast<int>(u(rng) * 5) % 5;
    Eigen::VectorXf e = s.expression_protos[e_id];
    for (int j = 0; j < 84; ++j) e[j] += 0.3f * noise(rng);
    EXPECT_TRUE(s.input.Add("img" + std::to_string(i), {p, l, e}).ok());
    s.pose.push_back(p);
    s.expression_id.push_back(e_id);
  }
  return s;
}

TEST(KMeansTest, FewerPointsThanClustersAndDuplicates) {
  Eigen::MatrixXf pts(2, 4);
  pts << 0, 0, 5, 5,  //
      0, 0, 5, 5;
  const KMeansResult r = KMeans(pts, 9, 20, 1);
  EXPECT_EQ(r.centres.cols(), 2);  // only 2 distinct points
  EXPECT_EQ(r.assignment[0], r.assignment[1]);
  EXPECT_NE(r.assignment[0], r.assignment[2]);
}

TEST(KMeansTest, DeterministicAndSeparatesBlobs) {
  std::mt19937_64 rng(9);
  std::normal_distribution<float> n(0, 0.1f);
  Eigen::MatrixXf pts(2, 300);
  for (int i = 0; i < 300; ++i) pts.col(i) = Eigen::Vector2f(10.0f * (i % 3) + n(rng), n(rng));
  const KMeansResult a = KMeans(pts, 3, 30, 4), b = KMeans(pts, 3, 30, 4);
  EXPECT_EQ(a.assignment, b.assignment);
  ASSERT_EQ(a.centres.cols(), 3);
  for (int i = 3; i < 300; ++i) EXPECT_EQ(a.assignment[i], a.assignment[i % 3]);
}

TEST(TreeTest, PaperShapeAndCounts) {
  Synthetic s = MakeSynthetic(2000, 1);
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(s.input, TreeOptions{});
  ASSERT_TRUE(tree.ok()) << tree.status();
  EXPECT_EQ(tree->nodes()[0].children.size(), 9u);  // 9 pose centres
  EXPECT_EQ(tree->Leaves().size(), 27u);            // 27 lighting centres / flat lists
  // (2, 3, 1) retrieves 6 images (paper §3.1).
  QueryOptions q;
  q.counts = {2, 3, 1};
  absl::StatusOr<std::vector<QueryMatch>> m =
      tree->Query({Eigen::Vector2f(0, 0), s.input.levels[1].col(0), s.expression_protos[0]}, q);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->size(), 6u);
}

TEST(TreeTest, QTwoEqualsKTwoReturnsAllLightingClusters) {
  Synthetic s = MakeSynthetic(1500, 2);
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(s.input, TreeOptions{});
  ASSERT_TRUE(tree.ok());
  QueryOptions q;
  q.counts = {1, 3, 2};
  // No lighting feature needed: all 3 lighting clusters are kept.
  absl::StatusOr<std::vector<QueryMatch>> m =
      tree->Query({Eigen::Vector2f(5, 30), Eigen::VectorXf(), s.expression_protos[2]}, q);
  ASSERT_TRUE(m.ok()) << m.status();
  std::set<int> lighting_clusters;
  for (const QueryMatch& x : *m) lighting_clusters.insert(x.path[1]);
  const int pose_node = tree->nodes()[0].children[(*m)[0].path[0]];
  EXPECT_EQ(lighting_clusters.size(), tree->nodes()[pose_node].children.size());
  EXPECT_EQ(lighting_clusters.size(), 3u);
  // The three illuminants really are separated: each leaf holds one illuminant only.
  std::set<int> illuminants;
  for (const QueryMatch& x : *m) illuminants.insert(x.item % 3);
  EXPECT_EQ(illuminants.size(), 3u);
  // A lighting count below k_2 without a lighting feature is an error that says why.
  q.counts = {1, 2, 2};
  m = tree->Query({Eigen::Vector2f(5, 30), Eigen::VectorXf(), s.expression_protos[2]}, q);
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), testing::HasSubstr("needs it to choose"));
}

TEST(TreeTest, RetrievalMatchesKnownPoses) {
  Synthetic s = MakeSynthetic(3000, 3);
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(s.input, TreeOptions{});
  ASSERT_TRUE(tree.ok());
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<float> pitch(-15, 15), yaw(-50, 50);
  double sum_err = 0, sum_err_strict = 0;
  int n = 0, n_strict = 0, expr_ok = 0;
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector2f p(pitch(rng), yaw(rng));
    const int e = i % 5;
    QueryOptions q;
    q.counts = {2, 3, 2};
    q.leaf_weights = TurntableOptions{}.leaf_weights;  // pose + expression (turntable ranking)
    absl::StatusOr<std::vector<QueryMatch>> m = tree->Query({p, Eigen::VectorXf(), s.expression_protos[e]}, q);
    ASSERT_TRUE(m.ok()) << m.status();
    ASSERT_FALSE(m->empty());
    for (const QueryMatch& x : *m) {
      sum_err += (s.pose[x.item] - p).norm();
      expr_ok += s.expression_id[x.item] == e;
      ++n;
    }
    // Paper-exact ranking (expression only in the leaf): poses are as good as the pose
    // cluster, reported but not held to the 7 degree bound.
    QueryOptions strict;
    strict.counts = {1, 3, 2};
    m = tree->Query({p, Eigen::VectorXf(), s.expression_protos[e]}, strict);
    ASSERT_TRUE(m.ok());
    for (const QueryMatch& x : *m) {
      sum_err_strict += (s.pose[x.item] - p).norm();
      ++n_strict;
    }
  }
  std::printf("mean pose error of matches: %.2f deg (pose+expression leaf), %.2f deg (expression-only leaf); "
              "expression id right %.0f%%\n",
              sum_err / n, sum_err_strict / n_strict, 100.0 * expr_ok / n);
  EXPECT_LE(sum_err / n, kMaxMeanMatchPoseErrorDeg);
  EXPECT_GE(static_cast<double>(expr_ok) / n, 0.9);
}

TEST(TreeTest, FewerImagesThanClusters) {
  Synthetic s = MakeSynthetic(5, 4);
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(s.input, TreeOptions{});
  ASSERT_TRUE(tree.ok()) << tree.status();
  EXPECT_LE(tree->nodes()[0].children.size(), 5u);
  QueryOptions q;
  q.counts = {9, 3, 10};
  absl::StatusOr<std::vector<QueryMatch>> m =
      tree->Query({Eigen::Vector2f(0, 0), Eigen::VectorXf(), s.expression_protos[0]}, q);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->size(), 5u);  // every image, once
}

TEST(TreeTest, IdenticalFeaturesCollapseEmptyClusters) {
  TreeInput in;
  for (int i = 0; i < 20; ++i) {
    ASSERT_TRUE(in.Add(std::to_string(i), {Eigen::Vector2f(1, 1), Eigen::VectorXf::Ones(3), Eigen::VectorXf::Zero(4)}).ok());
  }
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(in, TreeOptions{});
  ASSERT_TRUE(tree.ok());
  EXPECT_EQ(tree->nodes()[0].children.size(), 1u);
  EXPECT_EQ(tree->Leaves().size(), 1u);
}

TEST(TreeTest, BadInputSaysWhy) {
  absl::StatusOr<HierarchicalTree> t = HierarchicalTree::Build(TreeInput{}, TreeOptions{});
  EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(t.status().message(), testing::HasSubstr("0 images"));
  TreeInput in;
  ASSERT_TRUE(in.Add("a", {Eigen::Vector2f(1, 1), Eigen::VectorXf::Ones(3)}).ok());
  const absl::Status add = in.Add("b", {Eigen::Vector2f(1, 1), Eigen::VectorXf::Ones(4)});
  EXPECT_EQ(add.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(add.message(), testing::HasSubstr("expected 3"));
  t = HierarchicalTree::Build(in, TreeOptions{});  // 2 levels but 2 counts
  EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(t.status().message(), testing::HasSubstr("cluster counts"));
}

TEST(TurntableTest, GridQueriesGiveDedupedTargetSizedSet) {
  Synthetic s = MakeSynthetic(4000, 5);
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(s.input, TreeOptions{});
  ASSERT_TRUE(tree.ok());
  // A pitch x yaw grid like the turntable: 5 x 13 = 65 views, neutral expression 0.
  std::vector<std::vector<Eigen::VectorXf>> queries;
  std::vector<Eigen::Vector2f> qpose;
  for (float p = -20; p <= 20; p += 10)
    for (float y = -60; y <= 60; y += 10) {
      queries.push_back({Eigen::Vector2f(p, y), Eigen::VectorXf(), s.expression_protos[0]});
      qpose.push_back({p, y});
    }
  absl::StatusOr<TurntableResult> r = MatchTurntable(*tree, queries);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->below_target) << r->note;
  EXPECT_GE(r->matches.size(), 200u);
  EXPECT_LE(r->matches.size(), 300u);
  std::set<int> unique;
  double err = 0;
  for (const TurntableMatch& m : r->matches) {
    unique.insert(m.item);
    err += (s.pose[m.item] - qpose[m.query]).norm();
  }
  EXPECT_EQ(unique.size(), r->matches.size());
  std::printf("turntable: %zu matches, mean pose error %.2f deg\n", r->matches.size(), err / r->matches.size());
  EXPECT_LE(err / r->matches.size(), kMaxMeanMatchPoseErrorDeg);
}

TEST(TurntableTest, SmallTreeIsBelowTargetWithANote) {
  Synthetic s = MakeSynthetic(50, 6);
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(s.input, TreeOptions{});
  ASSERT_TRUE(tree.ok());
  absl::StatusOr<TurntableResult> r =
      MatchTurntable(*tree, {{Eigen::Vector2f(0, 0), Eigen::VectorXf(), s.expression_protos[0]}});
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->below_target);
  EXPECT_THAT(r->note, testing::HasSubstr("the tree holds 50"));
}

TEST(TreeIoTest, RoundTripThroughBytesAndObjectStore) {
  Synthetic s = MakeSynthetic(800, 7);
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(s.input, TreeOptions{});
  ASSERT_TRUE(tree.ok());
  const std::string bytes = SerializeTree(*tree);
  absl::StatusOr<HierarchicalTree> back = DeserializeTree(bytes);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ids(), tree->ids());
  EXPECT_EQ(back->level_names(), tree->level_names());
  QueryOptions q;
  q.counts = {2, 3, 3};
  const std::vector<Eigen::VectorXf> query = {Eigen::Vector2f(3, -20), s.input.levels[1].col(4),
                                              s.expression_protos[1]};
  absl::StatusOr<std::vector<QueryMatch>> a = tree->Query(query, q), b = back->Query(query, q);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->size(), b->size());
  for (size_t i = 0; i < a->size(); ++i) EXPECT_EQ((*a)[i].item, (*b)[i].item);

  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  ASSERT_TRUE(SaveTree(*store, "trees/person1.kdtree", *tree).ok());
  absl::StatusOr<HierarchicalTree> loaded = LoadTree(*store, "trees/person1.kdtree");
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->num_items(), 800);
  const absl::StatusOr<HierarchicalTree> missing = LoadTree(*store, "trees/none.kdtree");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
}

TEST(TreeIoTest, OtherVersionAndCorruptDataFailClearly) {
  Synthetic s = MakeSynthetic(40, 8);
  absl::StatusOr<HierarchicalTree> tree = HierarchicalTree::Build(s.input, TreeOptions{});
  ASSERT_TRUE(tree.ok());
  std::string bytes = SerializeTree(*tree);
  std::string v2 = bytes;
  v2[8] = 2;  // version field follows the 8-byte magic
  absl::StatusOr<HierarchicalTree> r = DeserializeTree(v2);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), testing::HasSubstr("format version 2"));
  EXPECT_THAT(r.status().message(), testing::HasSubstr("rebuild the tree"));

  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  ASSERT_TRUE(store->Put("trees/old.kdtree", v2).ok());
  r = LoadTree(*store, "trees/old.kdtree");
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), testing::HasSubstr("trees/old.kdtree"));

  r = DeserializeTree("hello world, not a tree");
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), testing::HasSubstr("not a k-d tree"));
  r = DeserializeTree(bytes.substr(0, bytes.size() / 2));
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), testing::HasSubstr("truncated"));
}

}  // namespace
}  // namespace avatar::curation

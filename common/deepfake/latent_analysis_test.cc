#include "common/deepfake/latent_analysis.h"

#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace avatar::deepfake {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr double kTol = 1e-6;

Latents Points(const std::vector<std::vector<float>>& rows) {
  Latents m(rows.size(), rows[0].size());
  for (size_t i = 0; i < rows.size(); ++i) {
    for (size_t j = 0; j < rows[i].size(); ++j) m(i, j) = rows[i][j];
  }
  return m;
}

TEST(LatentAnalysisTest, KnnDistancesAndScores) {
  const Latents to = Points({{0, 0}, {1, 0}, {2, 0}, {3, 0}});
  const Latents from = Points({{1, 1}, {10, 0}});
  absl::StatusOr<CrossSetDistances> d = DistancesToSet(from, to, 2);
  ASSERT_TRUE(d.ok()) << d.status();
  // (1,1): nearest (1,0) at 1 and (0,0)/(2,0) at sqrt 2.
  EXPECT_NEAR(d->knn_distance[0], (1 + std::sqrt(2.0)) / 2, kTol);
  EXPECT_NEAR(d->knn_distance[1], (7 + 8) / 2.0, kTol);
  // Leave-one-out 2-NN spacing within `to`: 1.5, 1, 1, 1.5 -> median 1.25.
  EXPECT_NEAR(d->to_median_spacing, 1.25, kTol);
  EXPECT_NEAR(d->outlier_score[1], 7.5 / 1.25, kTol);
}

TEST(LatentAnalysisTest, SelectsTheFarthestPercent) {
  absl::StatusOr<std::vector<int>> s = SelectFarthest({0.1, 5, 3, 5, 0.2}, 40);
  ASSERT_TRUE(s.ok());
  EXPECT_THAT(*s, ElementsAre(1, 3));
  EXPECT_TRUE(SelectFarthest({1, 2}, 0)->empty());
  EXPECT_EQ(SelectFarthest({1, 2}, 100)->size(), 2u);
  EXPECT_THAT(SelectFarthest({1}, 120).status().message(), HasSubstr("percent must be in"));
}

TEST(LatentAnalysisTest, FindsPlantedOutliersBothWays) {
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0, 1);
  Latents a(100, 16), b(80, 16);
  for (int i = 0; i < a.size(); ++i) a.data()[i] = g(rng);
  for (int i = 0; i < b.size(); ++i) b.data()[i] = g(rng);
  for (int i : {3, 50}) a.row(i).array() += 12;   // real samples with no synthetic match
  for (int i : {7, 21, 60, 79}) b.row(i).array() -= 9;  // synthetic samples unlike any real
  absl::StatusOr<LatentAnalysis> r = AnalyzeLatents(a, b, 5, 5.0);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->b_farthest_from_a.size(), 4u);
  std::vector<int> bf = r->b_farthest_from_a;
  std::sort(bf.begin(), bf.end());
  EXPECT_THAT(bf, ElementsAre(7, 21, 60, 79));
  ASSERT_EQ(r->a_farthest_from_b.size(), 5u);
  std::vector<int> af(r->a_farthest_from_b.begin(), r->a_farthest_from_b.begin() + 2);
  std::sort(af.begin(), af.end());
  EXPECT_THAT(af, ElementsAre(3, 50));
  EXPECT_GT(r->a_to_b.outlier_score[3], 2.0);
  EXPECT_LT(r->a_to_b.outlier_score[0], 2.0);
}

TEST(LatentAnalysisTest, RejectsBadShapes) {
  const Latents a = Points({{0, 0}, {1, 1}});
  const Latents c = Points({{0, 0, 0}, {1, 1, 1}});
  EXPECT_THAT(DistancesToSet(a, c, 1).status().message(), HasSubstr("different widths"));
  absl::Status s = DistancesToSet(a, a, 2).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("k must be in [1, rows(to) - 1]"));
}

}  // namespace
}  // namespace avatar::deepfake

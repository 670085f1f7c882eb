#include "common/motion/dataset_expansion.h"

#include <gtest/gtest.h>

namespace avatar::motion {
namespace {

RigSample Solve(double yaw, float w0, float w1) {
  RigSample s;
  s.yaw_deg = yaw;
  s.pitch_deg = 2;
  s.weights = Eigen::VectorXf::Zero(52);
  s.weights[0] = w0;
  s.weights[1] = w1;
  return s;
}

TEST(ExpandGapsTest, GivesTheSolveJitteredCopiesAndInterpolations) {
  const std::vector<RigSample> gaps = {Solve(-30, 0.5f, 0.9f), Solve(40, 0.2f, 0.0f)};
  DatasetExpansionOptions o;
  o.jitter_copies = 3;
  o.interpolations = 2;
  auto out = ExpandGaps(gaps, o, 100);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->size(), 2u * (1 + 3 + 2));
  for (size_t i = 0; i < out->size(); ++i) EXPECT_EQ((*out)[i].index, 100 + static_cast<int>(i));
  // First gap: the solve itself, then copies whose controls are scaled by [0.8, 1.2].
  const auto& first = (*out)[0];
  EXPECT_EQ(first.weights, gaps[0].weights);
  for (int c = 1; c <= 3; ++c) {
    const RigSample& j = (*out)[c];
    EXPECT_EQ(j.yaw_deg, -30);
    EXPECT_GE(j.weights[0], 0.5f * 0.8f - 1e-6f);
    EXPECT_LE(j.weights[0], 0.5f * 1.2f + 1e-6f);
    EXPECT_LE(j.weights[1], 1.0f);  // 0.9 * 1.2 is clamped
    EXPECT_EQ(j.weights[2], 0.0f);  // an inactive control stays inactive
    EXPECT_NE(j.weights[0], 0.5f);
  }
  // Interpolations lie on the segment between the two gaps, pose and weights alike.
  for (int c = 4; c <= 5; ++c) {
    const RigSample& s = (*out)[c];
    const double a = (s.yaw_deg - 40) / (-30 - 40);
    ASSERT_GE(a, 0.0);
    ASSERT_LE(a, 1.0);
    EXPECT_NEAR(s.weights[0], a * 0.5 + (1 - a) * 0.2, 1e-5);
    EXPECT_NEAR(s.weights[1], a * 0.9, 1e-5);
  }
  auto again = ExpandGaps(gaps, o, 100);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ((*again)[1].weights, (*out)[1].weights);  // deterministic in the seed
}

TEST(ExpandGapsTest, OneGapHasNoInterpolationAndNoneGivesNothing) {
  DatasetExpansionOptions o;
  auto one = ExpandGaps({Solve(0, 0.3f, 0.3f)}, o);
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->size(), 1u + o.jitter_copies);
  auto none = ExpandGaps({}, o);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
}

TEST(ExpandGapsTest, RejectsBadInput) {
  DatasetExpansionOptions o;
  o.jitter_min = 1.3;
  auto bad_opts = ExpandGaps({Solve(0, 0.1f, 0.1f)}, o);
  EXPECT_EQ(bad_opts.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad_opts.status().message().find("jitter range"), std::string::npos);
  RigSample nan = Solve(0, 0.1f, 0.1f);
  nan.weights[3] = std::nanf("");
  auto bad = ExpandGaps({Solve(0, 0.1f, 0.1f), nan}, DatasetExpansionOptions{});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("gap solve 1"), std::string::npos);
}

}  // namespace
}  // namespace avatar::motion

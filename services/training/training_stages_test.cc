// RetrainOptions: the settings tools (motion_rerun, appearance_eval) re-train a job's
// deepfake with. The train stage itself runs end to end in tests/integration/platform_test.
#include "services/training/training_stages.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace avatar {
namespace {

using ::testing::HasSubstr;

TEST(RetrainOptionsTest, AppliesTheSettingsWithoutAWallCap) {
  RetrainSettings s;
  s.steps = 700;
  s.learning_rate = 2e-4;
  s.priority_weight = 3;
  s.dssim_weight = 0.5;
  s.batch_size = 8;
  absl::StatusOr<TrainingStageOptions> o = RetrainOptions(s);
  ASSERT_TRUE(o.ok()) << o.status();
  EXPECT_EQ(o->default_steps, 700);
  EXPECT_EQ(o->max_wall_s, 0);
  EXPECT_EQ(o->base.learning_rate, 2e-4);
  EXPECT_EQ(o->base.loss.priority_weight, 3);
  EXPECT_EQ(o->motion_priority_weight, 3);
  EXPECT_EQ(o->base.loss.recon_dssim_weight, 0.5);
  EXPECT_EQ(o->base.batch_size, 8);

  // Unset values keep the stage's defaults.
  RetrainSettings only_steps;
  only_steps.steps = 10;
  o = RetrainOptions(only_steps);
  ASSERT_TRUE(o.ok());
  const TrainingStageOptions defaults;
  EXPECT_EQ(o->base.learning_rate, defaults.base.learning_rate);
  EXPECT_EQ(o->base.loss.priority_weight, defaults.base.loss.priority_weight);
  EXPECT_EQ(o->motion_priority_weight, defaults.motion_priority_weight);
  EXPECT_EQ(o->base.batch_size, defaults.base.batch_size);
}

TEST(RetrainOptionsTest, RejectsSettingsWithoutStepsAndInvalidValues) {
  EXPECT_TRUE(RetrainOptions(RetrainSettings{}).ok());  // nothing to retrain
  RetrainSettings s;
  s.priority_weight = 2;
  absl::StatusOr<TrainingStageOptions> o = RetrainOptions(s);
  EXPECT_EQ(o.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(o.status().message(), HasSubstr("step count > 0"));
  s.steps = 5;
  s.batch_size = 0;
  EXPECT_EQ(RetrainOptions(s).status().code(), absl::StatusCode::kInvalidArgument);
  s.batch_size = -1;
  s.learning_rate = 0;
  EXPECT_EQ(RetrainOptions(s).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace avatar

#include "services/training/retrain_flags.h"

#include "absl/flags/flag.h"

ABSL_FLAG(int, retrain_steps, 0,
          "> 0: first re-train the job's deepfake from scratch for this many steps (under the "
          "tool's output prefix, train/; no wall cap) and use it instead of the job's");
ABSL_FLAG(double, train_learning_rate, -1, "with --retrain_steps: Adam learning rate");
ABSL_FLAG(double, train_priority_weight, -1,
          "with --retrain_steps: weight of the eyes-and-mouth priority L1");
ABSL_FLAG(double, train_dssim_weight, -1,
          "with --retrain_steps: DSSIM weight of the reconstruction");
ABSL_FLAG(int, train_batch_size, -1, "with --retrain_steps: batch per side");

namespace avatar {

RetrainSettings RetrainSettingsFromFlags() {
  RetrainSettings s;
  s.steps = absl::GetFlag(FLAGS_retrain_steps);
  s.learning_rate = absl::GetFlag(FLAGS_train_learning_rate);
  s.priority_weight = absl::GetFlag(FLAGS_train_priority_weight);
  s.dssim_weight = absl::GetFlag(FLAGS_train_dssim_weight);
  s.batch_size = absl::GetFlag(FLAGS_train_batch_size);
  return s;
}

}  // namespace avatar

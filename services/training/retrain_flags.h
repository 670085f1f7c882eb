// Command-line settings for re-training a finished job's deepfake, shared by the evaluation
// tools appearance_eval and motion_rerun: --retrain_steps and, with it, --train_learning_rate,
// --train_priority_weight, --train_dssim_weight, --train_batch_size (-1: the stage's default).
#ifndef AVATAR_SERVICES_TRAINING_RETRAIN_FLAGS_H_
#define AVATAR_SERVICES_TRAINING_RETRAIN_FLAGS_H_

#include "services/training/training_stages.h"

namespace avatar {

// The flags' values (validated by RetrainOptions).
RetrainSettings RetrainSettingsFromFlags();

}  // namespace avatar

#endif  // AVATAR_SERVICES_TRAINING_RETRAIN_FLAGS_H_

// Stages of the training worker: "train" — the deepfake (METHOD.md §3) between the curated
// real crops (A) and the synthetic turntable renders (B), checkpointed to the object store so
// a retried or resumed stage continues the same run.
#ifndef AVATAR_SERVICES_TRAINING_TRAINING_STAGES_H_
#define AVATAR_SERVICES_TRAINING_TRAINING_STAGES_H_

#include "services/stage/stage.h"

namespace avatar {

struct TrainingStageOptions {
  // Defaults when the job leaves them 0 (sized for a 2-core CPU; see docs/PERFORMANCE.md).
  int default_resolution = 64;
  int default_steps = 1000;
  // Wall-clock cap of one train stage in seconds (0: none).
  double max_wall_s = 600;
  int checkpoint_every = 500;
  int preview_every = 250;
};

void RegisterTrainingStages(const TrainingStageOptions& options, StageRegistry* registry);

absl::StatusOr<StageResult> RunTrainStage(const TrainingStageOptions& options,
                                          const StageContext& context);

}  // namespace avatar

#endif  // AVATAR_SERVICES_TRAINING_TRAINING_STAGES_H_

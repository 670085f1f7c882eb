// Stages of the training worker: "train" — the deepfake (METHOD.md §3) between the curated
// real crops (A) and the synthetic turntable renders (B), checkpointed to the object store so
// a retried or resumed stage continues the same run.
#ifndef AVATAR_SERVICES_TRAINING_TRAINING_STAGES_H_
#define AVATAR_SERVICES_TRAINING_TRAINING_STAGES_H_

#include "common/deepfake/options.h"
#include "services/stage/stage.h"

namespace avatar {

struct TrainingStageOptions {
  // Architecture, losses and optimiser of every train stage; the fields below and the job's
  // options (resolution, steps) override its resolution and budget.
  deepfake::TrainOptions base;
  // Eyes-and-mouth priority (LossOptions::priority_weight) of the TrackMotion segmentation
  // deepfake, in place of base's there. Off: weight 3 keeps the mouth in the regressor's
  // embedding but did not make the tracking better in every measured run (docs/PERFORMANCE.md
  // "What the regressor's embedding knows").
  double motion_priority_weight = 0.0;
  // Defaults when the job leaves them 0 (sized for a 2-core CPU; see docs/PERFORMANCE.md).
  int default_resolution = 64;
  int default_steps = 1000;
  // Wall-clock cap of one train stage in seconds (0: none).
  double max_wall_s = 600;
  int checkpoint_every = 500;
  int preview_every = 250;
};

// What a tool that re-trains a finished job's deepfake (motion_rerun, appearance_eval)
// changes; a negative value keeps the stage's default.
struct RetrainSettings {
  int steps = 0;  // > 0: re-train from scratch for this many steps
  double learning_rate = -1;
  double priority_weight = -1;
  double dssim_weight = -1;
  int batch_size = -1;
};
// The train-stage options for s (no wall cap; priority_weight sets both kinds of job's);
// INVALID_ARGUMENT when a setting is given
// without steps > 0, or the result does not validate.
absl::StatusOr<TrainingStageOptions> RetrainOptions(const RetrainSettings& s);

void RegisterTrainingStages(const TrainingStageOptions& options, StageRegistry* registry);

absl::StatusOr<StageResult> RunTrainStage(const TrainingStageOptions& options,
                                          const StageContext& context);

}  // namespace avatar

#endif  // AVATAR_SERVICES_TRAINING_TRAINING_STAGES_H_

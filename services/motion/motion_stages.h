// Stages of the motion worker (issue #7, METHOD.md §7–9): "synth-dataset" (the random
// segmentation set), "solve" (per-frame head pose + 52 ARKit weights) and "export" (animated
// performance.glb, Live Link Face CSV, JSON curves, preview MP4). This build solves with the
// landmark fitter (--solver=landmarks); the inverse-rendering and regressor solvers are not
// in it yet, so a job asking for them fails at synth-dataset with FAILED_PRECONDITION
// "solver '<name>' not available in this build" before anything expensive runs.
#ifndef AVATAR_SERVICES_MOTION_MOTION_STAGES_H_
#define AVATAR_SERVICES_MOTION_MOTION_STAGES_H_

#include <string>

#include "common/fit/expression_fit.h"
#include "common/motion/preview_video.h"
#include "common/motion/random_rig_set.h"
#include "services/stage/stage.h"

namespace avatar {

struct MotionStageOptions {
  motion::RandomRigSetOptions synthetic;  // count: MotionOptions.synthetic_samples overrides
  fit::ExpressionFitOptions landmark_fit;
  motion::PreviewOptions preview;
  // Preview frames rendered per second of video at most (all frames below this rate).
  double preview_max_fps = 30;
};

// The job's solver name with the default applied ("regressor").
std::string EffectiveSolver(const v1::StageRequest& request);
// Whether this build can run the named solver.
bool SolverAvailable(const std::string& solver);

void RegisterMotionStages(const MotionStageOptions& options, StageRegistry* registry);

absl::StatusOr<StageResult> RunSynthDatasetStage(const MotionStageOptions& options,
                                                 const StageContext& context);
absl::StatusOr<StageResult> RunSolveStage(const MotionStageOptions& options,
                                          const StageContext& context);
absl::StatusOr<StageResult> RunMotionExportStage(const MotionStageOptions& options,
                                                 const StageContext& context);

}  // namespace avatar

#endif  // AVATAR_SERVICES_MOTION_MOTION_STAGES_H_

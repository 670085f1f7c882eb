// Stages of the motion worker (issue #7, METHOD.md §7–9): "synth-dataset" (the random
// segmentation set), "solve" (per-frame head pose + 52 ARKit weights) and "export" (animated
// performance.glb, Live Link Face CSV, JSON curves, preview MP4). Solvers in this build:
// "landmarks" (pose + weights fitted to the 68 landmarks; synth-dataset and train are skipped)
// and "inverse-rendering" (METHOD.md §8: the segmentation deepfake D_S(E(I)) of each frame's
// aligned crop, matched by the differentiable T_seg render from the landmark solve). The
// regressor is not built yet: a job asking for it fails at synth-dataset with
// FAILED_PRECONDITION "solver 'regressor' not available in this build" before anything
// expensive runs.
#ifndef AVATAR_SERVICES_MOTION_MOTION_STAGES_H_
#define AVATAR_SERVICES_MOTION_MOTION_STAGES_H_

#include <string>

#include "common/diffrender/inverse_render.h"
#include "common/fit/expression_fit.h"
#include "common/motion/preview_video.h"
#include "common/motion/random_rig_set.h"
#include "services/stage/stage.h"

namespace avatar {

struct MotionStageOptions {
  // The random segmentation set (count sized for 2 cores; MotionOptions.synthetic_samples
  // overrides it).
  motion::RandomRigSetOptions synthetic = [] {
    motion::RandomRigSetOptions o;
    o.count = 1000;
    return o;
  }();
  diffrender::InverseRenderOptions inverse_rendering;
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

// The three training stages of METHOD.md §9 on tensors already checked and normalised by
// Regressor::Train (internal: includes <torch/torch.h>).
#ifndef AVATAR_COMMON_REGRESS_TRAIN_H_
#define AVATAR_COMMON_REGRESS_TRAIN_H_

#include <torch/torch.h>

#include "absl/status/statusor.h"
#include "common/regress/networks.h"
#include "common/regress/regressor.h"
#include "common/util/cancel.h"

namespace avatar::regress {

// All float, rows = samples. Pose and controls normalised to [0, 1] like the net outputs.
struct TrainingTensors {
  torch::Tensor synthetic_e;    // [N, D], standardised
  torch::Tensor pose;           // [N, 3]
  torch::Tensor jaw;            // [N, 4]   (JawControls() order)
  torch::Tensor expression;     // [N, 48]  (ExpressionControls() order)
  torch::Tensor synthetic_m;    // [N, 136]
  // [N, 136]: the per-axis deviation of the noise added to the synthetic rows' landmark
  // columns (the last 136 of synthetic_e) in stages 1 and 3, in standardised units;
  // undefined: none (RegressorOptions::landmark_input_noise_iod).
  torch::Tensor synthetic_input_noise;
  torch::Tensor real_input_noise;  // the same for real_e in stage 3 ([M, 136]; may be undefined)
  torch::Tensor real_e;         // [M, D], standardised; M may be 0
  torch::Tensor real_m;         // [M, 136]
  // Pseudo-labels of the real rows, as pose / jaw / expression; real_labelled [M] is 1 where
  // a row has one (0: its label rows are zeros and unused).
  torch::Tensor real_pose, real_jaw, real_expression, real_labelled;
  // [P, 2] long: rows of real_e that are neighbouring labelled frames, for stage 3's
  // interpolations (RegressorOptions::real_interpolation_fraction); undefined or P = 0: none.
  torch::Tensor real_neighbours;
};

// Runs stages 1-3 on nets (built from options and holding the embedding statistics).
// CANCELLED between steps; other failures come back as torch exceptions (the caller wraps).
absl::StatusOr<TrainingReport> RunStages(Networks& nets, const TrainingTensors& data,
                                         const CancelToken* cancel, const ProgressFn& progress);

}  // namespace avatar::regress

#endif  // AVATAR_COMMON_REGRESS_TRAIN_H_

// Command-line overrides of the landmark fitter's options (fit::ExpressionFitOptions), shared
// by the evaluation tools motion_eval (direct) and motion_rerun: --fit_prior,
// --fit_jaw_open_prior, --fit_l1_prior,
// --fit_rounds (-1: keep the default), --fit_joint_pose, --fit_noise_weighting.
#ifndef AVATAR_SERVICES_MOTION_FIT_FLAGS_H_
#define AVATAR_SERVICES_MOTION_FIT_FLAGS_H_

#include "absl/status/status.h"
#include "common/fit/expression_fit.h"

namespace avatar {

// Applies the --fit_* flags to *options; INVALID_ARGUMENT when the result does not validate.
absl::Status ApplyFitFlags(fit::ExpressionFitOptions* options);

}  // namespace avatar

#endif  // AVATAR_SERVICES_MOTION_FIT_FLAGS_H_

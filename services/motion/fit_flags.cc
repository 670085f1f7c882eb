#include "services/motion/fit_flags.h"

#include "absl/flags/flag.h"

ABSL_FLAG(double, fit_prior, -1,
          "landmark fit: ExpressionFitOptions.prior (L2 on the weights); -1 = the default");
ABSL_FLAG(double, fit_jaw_open_prior, -1,
          "landmark fit: ExpressionFitOptions.jaw_open_prior (L2 on jawOpen); -1 = the default");
ABSL_FLAG(double, fit_l1_prior, -1,
          "landmark fit: ExpressionFitOptions.l1_prior (L1 on the weights); -1 = the default");
ABSL_FLAG(int, fit_rounds, -1, "landmark fit: ExpressionFitOptions.rounds; -1 = the default");
ABSL_FLAG(bool, fit_joint_pose, avatar::fit::ExpressionFitOptions{}.joint_pose,
          "landmark fit: ExpressionFitOptions.joint_pose (pose solved with the weights; false: "
          "alternating)");
ABSL_FLAG(bool, fit_noise_weighting, avatar::fit::ExpressionFitOptions{}.weight_by_detector_noise,
          "landmark fit: ExpressionFitOptions.weight_by_detector_noise (landmarks weighted by "
          "the calibration's noise model)");

namespace avatar {

absl::Status ApplyFitFlags(fit::ExpressionFitOptions* options) {
  if (absl::GetFlag(FLAGS_fit_prior) >= 0) options->prior = absl::GetFlag(FLAGS_fit_prior);
  if (absl::GetFlag(FLAGS_fit_jaw_open_prior) >= 0) {
    options->jaw_open_prior = absl::GetFlag(FLAGS_fit_jaw_open_prior);
  }
  if (absl::GetFlag(FLAGS_fit_l1_prior) >= 0) options->l1_prior = absl::GetFlag(FLAGS_fit_l1_prior);
  if (absl::GetFlag(FLAGS_fit_rounds) >= 0) options->rounds = absl::GetFlag(FLAGS_fit_rounds);
  options->joint_pose = absl::GetFlag(FLAGS_fit_joint_pose);
  options->weight_by_detector_noise = absl::GetFlag(FLAGS_fit_noise_weighting);
  return options->Validate();
}

}  // namespace avatar

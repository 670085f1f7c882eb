// Torch-free parts of regressor.h: RegressorOptions::Validate and the jaw/expression split
// of the 52 ARKit controls.
#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/regress/regressor.h"
#include "common/rig/arkit.h"

namespace avatar::regress {
namespace {

absl::Status Invalid(absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("RegressorOptions: ", what));
}

absl::Status CheckWidths(const std::vector<int>& widths, absl::string_view name) {
  for (size_t i = 0; i < widths.size(); ++i) {
    if (widths[i] < 1) {
      return Invalid(absl::StrCat(name, "[", i, "] = ", widths[i], " must be >= 1"));
    }
    if (widths[i] > 65536) {
      return Invalid(absl::StrCat(name, "[", i, "] = ", widths[i], " is over 65536"));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckRange(double range_deg, absl::string_view name) {
  if (!std::isfinite(range_deg) || range_deg <= 0 || range_deg > 180) {
    return Invalid(absl::StrCat(name, " = ", range_deg, " must be in (0, 180]"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status RegressorOptions::Validate() const {
  if (absl::Status s = CheckWidths(pose_hidden, "pose_hidden"); !s.ok()) return s;
  if (absl::Status s = CheckWidths(jaw_hidden, "jaw_hidden"); !s.ok()) return s;
  if (absl::Status s = CheckWidths(expression_hidden, "expression_hidden"); !s.ok()) return s;
  if (absl::Status s = CheckWidths(landmark_hidden, "landmark_hidden"); !s.ok()) return s;
  if (!std::isfinite(leaky_slope) || leaky_slope < 0 || leaky_slope >= 1) {
    return Invalid(absl::StrCat("leaky_slope = ", leaky_slope, " must be in [0, 1)"));
  }
  if (!std::isfinite(weight_output_margin) || weight_output_margin < 0 ||
      weight_output_margin > 0.5) {
    return Invalid(
        absl::StrCat("weight_output_margin = ", weight_output_margin, " must be in [0, 0.5]"));
  }
  if (!landmark_input_noise_iod.empty()) {
    if (!landmark_inputs) return Invalid("landmark_input_noise_iod needs landmark_inputs");
    if (landmark_input_noise_iod.size() != kNumLandmarks) {
      return Invalid(absl::StrCat("landmark_input_noise_iod has ", landmark_input_noise_iod.size(),
                                  " entries, expected ", kNumLandmarks));
    }
    for (size_t k = 0; k < landmark_input_noise_iod.size(); ++k) {
      const double v = landmark_input_noise_iod[k];
      if (!std::isfinite(v) || v < 0 || v > 1) {
        return Invalid(
            absl::StrCat("landmark_input_noise_iod[", k, "] = ", v, " must be in [0, 1]"));
      }
    }
  }
  if (!std::isfinite(real_landmark_input_noise_scale) || real_landmark_input_noise_scale < 0) {
    return Invalid(absl::StrCat("real_landmark_input_noise_scale = ",
                                real_landmark_input_noise_scale, " must be >= 0"));
  }
  if (shared_statistics_columns < 0) {
    return Invalid(absl::StrCat("shared_statistics_columns = ", shared_statistics_columns,
                                " must be >= 0"));
  }
  if (shared_columns_of_landmarks && (!landmark_inputs || shared_statistics_columns == 0)) {
    return Invalid("shared_columns_of_landmarks needs landmark_inputs and shared_statistics_columns > 0");
  }
  if (!std::isfinite(real_embedding_noise) || real_embedding_noise < 0) {
    return Invalid(
        absl::StrCat("real_embedding_noise = ", real_embedding_noise, " must be >= 0"));
  }
  if (!std::isfinite(real_interpolation_fraction) || real_interpolation_fraction < 0 ||
      real_interpolation_fraction > 1) {
    return Invalid(absl::StrCat("real_interpolation_fraction = ", real_interpolation_fraction,
                                " must be in [0, 1]"));
  }
  if (real_interpolation_max_gap < 1) {
    return Invalid(absl::StrCat("real_interpolation_max_gap = ", real_interpolation_max_gap,
                                " must be >= 1"));
  }
  if (absl::Status s = CheckRange(pitch_range_deg, "pitch_range_deg"); !s.ok()) return s;
  if (absl::Status s = CheckRange(yaw_range_deg, "yaw_range_deg"); !s.ok()) return s;
  if (absl::Status s = CheckRange(roll_range_deg, "roll_range_deg"); !s.ok()) return s;
  // Stage 1 trains P, J, W and stage 2 trains L, so both need steps; stage 3 may be skipped
  // (it is the fine-tuning whose effect tests and reports compare against).
  if (stage1_steps < 1) {
    return Invalid(absl::StrCat("stage1_steps = ", stage1_steps, " must be >= 1"));
  }
  if (stage2_steps < 1) {
    return Invalid(absl::StrCat("stage2_steps = ", stage2_steps, " must be >= 1"));
  }
  if (stage3_steps < 0) {
    return Invalid(absl::StrCat("stage3_steps = ", stage3_steps, " must be >= 0"));
  }
  if (batch_size < 1) return Invalid(absl::StrCat("batch_size = ", batch_size, " must be >= 1"));
  if (!std::isfinite(learning_rate) || learning_rate <= 0) {
    return Invalid(absl::StrCat("learning_rate = ", learning_rate, " must be > 0"));
  }
  if (!std::isfinite(stage3_learning_rate_scale) || stage3_learning_rate_scale <= 0) {
    return Invalid(absl::StrCat("stage3_learning_rate_scale = ", stage3_learning_rate_scale,
                                " must be > 0"));
  }
  if (!std::isfinite(landmark_delta) || landmark_delta < 0) {
    return Invalid(absl::StrCat("landmark_delta = ", landmark_delta, " must be >= 0"));
  }
  if (!std::isfinite(real_landmark_weight) || real_landmark_weight < 0) {
    return Invalid(
        absl::StrCat("real_landmark_weight = ", real_landmark_weight, " must be >= 0"));
  }
  if (!std::isfinite(real_label_weight) || real_label_weight < 0) {
    return Invalid(absl::StrCat("real_label_weight = ", real_label_weight, " must be >= 0"));
  }
  if (num_threads < 0) {
    return Invalid(absl::StrCat("num_threads = ", num_threads, " must be >= 0 (0 = all cores)"));
  }
  return absl::OkStatus();
}

const std::array<int, 4>& JawControls() {
  static const std::array<int, 4> kJaw = {rig::kJawForward, rig::kJawLeft, rig::kJawRight,
                                          rig::kJawOpen};
  return kJaw;
}

}  // namespace avatar::regress

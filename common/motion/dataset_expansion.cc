#include "common/motion/dataset_expansion.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "absl/strings/str_cat.h"

namespace avatar::motion {

absl::Status DatasetExpansionOptions::Validate() const {
  if (!(contraction_percent >= 0 && contraction_percent < 100)) {
    return absl::InvalidArgumentError(absl::StrCat("contraction_percent ", contraction_percent,
                                                   " not in [0, 100)"));
  }
  if (!(expansion_percent >= 0 && expansion_percent <= 100)) {
    return absl::InvalidArgumentError(absl::StrCat("expansion_percent ", expansion_percent,
                                                   " not in [0, 100]"));
  }
  if (jitter_copies < 0 || interpolations < 0) {
    return absl::InvalidArgumentError("jitter_copies and interpolations must be >= 0");
  }
  if (!(jitter_min > 0 && jitter_min <= jitter_max)) {
    return absl::InvalidArgumentError(absl::StrCat("jitter range [", jitter_min, ", ", jitter_max,
                                                   "] must satisfy 0 < min <= max"));
  }
  if (knn < 1) return absl::InvalidArgumentError("knn must be >= 1");
  return absl::OkStatus();
}

absl::StatusOr<std::vector<RigSample>> ExpandGaps(const std::vector<RigSample>& gap_solves,
                                                  const DatasetExpansionOptions& options,
                                                  int first_index) {
  if (absl::Status st = options.Validate(); !st.ok()) return st;
  for (size_t g = 0; g < gap_solves.size(); ++g) {
    const RigSample& s = gap_solves[g];
    if (s.weights.size() != gap_solves[0].weights.size() || s.weights.size() == 0 ||
        !s.weights.allFinite() || !std::isfinite(s.pitch_deg) || !std::isfinite(s.yaw_deg) ||
        !std::isfinite(s.roll_deg)) {
      return absl::InvalidArgumentError(absl::StrCat("gap solve ", g, " has bad weights or angles"));
    }
  }
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<float> factor(static_cast<float>(options.jitter_min),
                                               static_cast<float>(options.jitter_max));
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<RigSample> out;
  auto add = [&](RigSample s) {
    s.weights = s.weights.cwiseMax(0.0f).cwiseMin(1.0f);
    s.index = first_index + static_cast<int>(out.size());
    out.push_back(std::move(s));
  };
  const int n = static_cast<int>(gap_solves.size());
  for (int g = 0; g < n; ++g) {
    const RigSample& base = gap_solves[g];
    add(base);
    for (int c = 0; c < options.jitter_copies; ++c) {
      RigSample s = base;
      for (int k = 0; k < s.weights.size(); ++k) s.weights[k] *= factor(rng);
      add(std::move(s));
    }
    if (n < 2) continue;
    for (int c = 0; c < options.interpolations; ++c) {
      // Another gap, uniformly among the other n - 1.
      int other = static_cast<int>(unit(rng) * (n - 1));
      other = std::min(other, n - 2);
      if (other >= g) ++other;
      const RigSample& b = gap_solves[other];
      const double a = unit(rng);
      RigSample s = base;
      s.pitch_deg = a * base.pitch_deg + (1 - a) * b.pitch_deg;
      s.yaw_deg = a * base.yaw_deg + (1 - a) * b.yaw_deg;
      s.roll_deg = a * base.roll_deg + (1 - a) * b.roll_deg;
      s.weights = static_cast<float>(a) * base.weights + static_cast<float>(1 - a) * b.weights;
      add(std::move(s));
    }
  }
  return out;
}

}  // namespace avatar::motion

// Dataset expansion of METHOD.md §7.2: real frames the synthetic set does not cover ("gaps",
// found in the deepfake's latent space by the caller) are solved by another solver, and each
// gap solve becomes new synthetic parameter vectors: the solve itself, jittered copies (every
// control scaled by its own factor d_i in [0.8, 1.2]) and interpolations a w1 + (1 - a) w2
// between gap solves. The caller renders them with T_seg and prunes outliers again.
#ifndef AVATAR_COMMON_MOTION_DATASET_EXPANSION_H_
#define AVATAR_COMMON_MOTION_DATASET_EXPANSION_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/motion/random_rig_set.h"

namespace avatar::motion {

struct DatasetExpansionOptions {
  // §7.1: the share of synthetic samples dropped as latent outliers against the real set
  // (the paper's ~20 %). 0 = no contraction.
  double contraction_percent = 20;
  // §7.2: the share of real frames, farthest from the synthetic set, treated as gaps.
  // 0 = no expansion.
  double expansion_percent = 20;
  // Per gap: jittered copies (controls scaled by U[jitter_min, jitter_max] each, clamped to
  // [0, 1]) and interpolations with another gap chosen at random (a ~ U[0, 1], pose too).
  int jitter_copies = 3;
  double jitter_min = 0.8;
  double jitter_max = 1.2;
  int interpolations = 2;
  // Neighbours for the latent k-NN distances (deepfake::DistancesToSet).
  int knn = 5;
  uint64_t seed = 1;  // same seed, same expansion (std::mt19937_64)
  absl::Status Validate() const;
};

// New parameter vectors from the gap solves (52 weights each, angles in the rig
// convention). Deterministic in options.seed; indices numbered from first_index. Each gap
// gives 1 + jitter_copies + interpolations samples (interpolations need >= 2 gaps).
absl::StatusOr<std::vector<RigSample>> ExpandGaps(const std::vector<RigSample>& gap_solves,
                                                  const DatasetExpansionOptions& options,
                                                  int first_index = 0);

}  // namespace avatar::motion

#endif  // AVATAR_COMMON_MOTION_DATASET_EXPANSION_H_

// Latent-space analysis for the dataset contraction/expansion of METHOD.md §7: how far
// each sample of one set lies from the other set in E's latent space, outlier scores and
// "the p % of set X farthest from set Y". Brute-force k-NN (sets are thousands, not
// millions). Torch-free.
#ifndef AVATAR_COMMON_DEEPFAKE_LATENT_ANALYSIS_H_
#define AVATAR_COMMON_DEEPFAKE_LATENT_ANALYSIS_H_

#include <vector>

#include "absl/status/statusor.h"
#include "common/deepfake/model.h"

namespace avatar::deepfake {

struct CrossSetDistances {
  // For each row of `from`: mean Euclidean distance to its k nearest rows of `to`.
  std::vector<double> knn_distance;
  // knn_distance divided by the median leave-one-out k-NN distance within `to`: about 1
  // for a sample as close to `to` as `to`'s own samples are to each other; >> 1 = outlier.
  std::vector<double> outlier_score;
  double to_median_spacing = 0;  // the divisor above
};

// k in [1, rows(to) - 1]; rows(to) >= 2; same column counts. INVALID_ARGUMENT otherwise.
absl::StatusOr<CrossSetDistances> DistancesToSet(const Latents& from, const Latents& to, int k);

// Indices of the round(percent / 100 * n) samples with the largest scores, largest first
// (ties by lower index). percent in [0, 100].
absl::StatusOr<std::vector<int>> SelectFarthest(const std::vector<double>& scores,
                                                double percent);

struct LatentAnalysis {
  CrossSetDistances a_to_b;  // each A sample vs set B
  CrossSetDistances b_to_a;  // each B sample vs set A
  std::vector<int> a_farthest_from_b;  // the percent % of A farthest from B
  std::vector<int> b_farthest_from_a;  // the percent % of B farthest from A
};

// Both directions at once; e.g. A = real, B = random synthetic: b_farthest_from_a are the
// synthetic samples to drop (§7.1), a_farthest_from_b the real gaps to fill (§7.2).
absl::StatusOr<LatentAnalysis> AnalyzeLatents(const Latents& a, const Latents& b, int k,
                                              double percent);

}  // namespace avatar::deepfake

#endif  // AVATAR_COMMON_DEEPFAKE_LATENT_ANALYSIS_H_

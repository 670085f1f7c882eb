// k-means with k-means++ seeding and a fixed seed, robust to fewer points than clusters,
// duplicate points and clusters that empty out (the tree's building block, METHOD.md §2).
#ifndef AVATAR_COMMON_CURATION_KMEANS_H_
#define AVATAR_COMMON_CURATION_KMEANS_H_

#include <cstdint>
#include <vector>

#include "Eigen/Core"

namespace avatar::curation {

struct KMeansResult {
  // dim x k_actual; k_actual <= k: fewer when there are fewer distinct points than k, or a
  // cluster ended up empty (it is dropped, never returned empty).
  Eigen::MatrixXf centres;
  std::vector<int> assignment;  // per point, index into centres' columns
};

// points: dim x n (one column per point), n >= 1, k >= 1. Deterministic for a given seed.
KMeansResult KMeans(const Eigen::MatrixXf& points, int k, int max_iterations, uint64_t seed);

}  // namespace avatar::curation

#endif  // AVATAR_COMMON_CURATION_KMEANS_H_

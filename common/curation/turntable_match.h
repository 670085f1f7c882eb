// Turntable matching (METHOD.md §5 step 3, paper §5.2): each turntable render (or pose of
// a pitch x yaw grid) queries the tree for its best pose+expression matches; results are
// deduplicated across queries and sized to a target (200-300 real images).
#ifndef AVATAR_COMMON_CURATION_TURNTABLE_MATCH_H_
#define AVATAR_COMMON_CURATION_TURNTABLE_MATCH_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "common/curation/hierarchical_tree.h"

namespace avatar::curation {

struct TurntableOptions {
  // Per-query counts (q_1..q_n). Default for (pose, lighting, expression): the 2 nearest
  // pose clusters, every lighting cluster (q_2 >= k_2: lighting variety), 4 per leaf.
  std::vector<int> counts = {2, 3, 4};
  // Leaf ranking weights per level (see QueryOptions::leaf_weights). Default for (pose,
  // lighting, expression): 1 deg^2 of pose ~ 4 mm^2 of summed expression offset, no
  // lighting (variety, not matching).
  std::vector<float> leaf_weights = {4.0f, 0.0f, 1.0f};
  int target_min = 200;
  int target_max = 300;
  // If fewer than target_min unique images came back, the per-leaf count is doubled and
  // the queries rerun, up to this many times.
  int max_widenings = 4;
  absl::Status Validate() const;
};

struct TurntableMatch {
  int item = 0;        // tree image index
  int query = 0;       // which query it was assigned to
  int rank = 0;        // its rank among that query's matches (0 = best)
  float leaf_distance = 0;
};

struct TurntableResult {
  std::vector<TurntableMatch> matches;  // unique items, round-robin over queries by rank
  bool below_target = false;            // fewer than target_min unique images exist/match
  std::string note;                     // e.g. why below target
};

// queries[i] is one feature vector per tree level (lighting may be empty when counts
// keep every lighting cluster). Each image goes to the query that ranks it best
// (earliest round), so every query contributes its best matches first.
absl::StatusOr<TurntableResult> MatchTurntable(const HierarchicalTree& tree,
                                               const std::vector<std::vector<Eigen::VectorXf>>& queries,
                                               const TurntableOptions& options = {});

}  // namespace avatar::curation

#endif  // AVATAR_COMMON_CURATION_TURNTABLE_MATCH_H_

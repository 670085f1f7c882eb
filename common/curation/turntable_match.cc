// Turntable matching: per-query tree queries, round-robin deduplication, widening.
#include "common/curation/turntable_match.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace avatar::curation {

absl::Status TurntableOptions::Validate() const {
  if (target_min < 1 || target_max < target_min) {
    return absl::InvalidArgumentError("TurntableOptions: need 1 <= target_min <= target_max");
  }
  if (max_widenings < 0) return absl::InvalidArgumentError("TurntableOptions.max_widenings must be >= 0");
  return absl::OkStatus();
}

absl::StatusOr<TurntableResult> MatchTurntable(const HierarchicalTree& tree,
                                               const std::vector<std::vector<Eigen::VectorXf>>& queries,
                                               const TurntableOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (queries.empty()) return absl::InvalidArgumentError("turntable matching needs at least one query pose");
  QueryOptions q;
  q.counts = options.counts;
  q.leaf_weights = options.leaf_weights;
  q.sort_by_leaf_distance = true;  // per query: closest pose+expression first
  TurntableResult result;
  for (int widen = 0;; ++widen) {
    std::vector<std::vector<QueryMatch>> lists;
    lists.reserve(queries.size());
    for (size_t i = 0; i < queries.size(); ++i) {
      absl::StatusOr<std::vector<QueryMatch>> m = tree.Query(queries[i], q);
      if (!m.ok()) {
        return absl::Status(m.status().code(), absl::StrCat("turntable query ", i, ": ", m.status().message()));
      }
      lists.push_back(*std::move(m));
    }
    result.matches.clear();
    std::vector<char> used(tree.num_items(), 0);
    size_t longest = 0;
    for (const auto& l : lists) longest = std::max(longest, l.size());
    for (size_t rank = 0; rank < longest && static_cast<int>(result.matches.size()) < options.target_max; ++rank) {
      for (size_t i = 0; i < lists.size() && static_cast<int>(result.matches.size()) < options.target_max; ++i) {
        if (rank >= lists[i].size()) continue;
        const QueryMatch& m = lists[i][rank];
        if (used[m.item]) continue;
        used[m.item] = 1;
        result.matches.push_back({m.item, static_cast<int>(i), static_cast<int>(rank), m.leaf_distance});
      }
    }
    const bool enough = static_cast<int>(result.matches.size()) >= options.target_min;
    if (enough || widen >= options.max_widenings ||
        static_cast<int>(result.matches.size()) >= tree.num_items()) {
      result.below_target = !enough;
      if (!enough) {
        result.note = absl::StrCat(result.matches.size(), " unique images matched (target ", options.target_min,
                                   "-", options.target_max, "; the tree holds ", tree.num_items(), ")");
      }
      return result;
    }
    q.counts.back() *= 2;
  }
}

}  // namespace avatar::curation

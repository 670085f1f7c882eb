// Hierarchical clustering "k-d tree" of METHOD.md §2 (paper §3.1): level i splits each
// node's images into k_i k-means clusters on feature f_i; the last level is a flat list.
// Query with counts (q_1..q_n) returns ranked images. Eigen only: callers convert features.
#ifndef AVATAR_COMMON_CURATION_HIERARCHICAL_TREE_H_
#define AVATAR_COMMON_CURATION_HIERARCHICAL_TREE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/util/cancel.h"

namespace avatar::curation {

// The images to index: n ids and, per feature level l, a dim_l x n matrix (column j =
// image j). Default levels: pose (2: pitch_deg, yaw_deg), lighting (36), expression (84).
struct TreeInput {
  std::vector<std::string> level_names;  // optional, for manifests ("pose", ...)
  std::vector<std::string> ids;
  std::vector<Eigen::MatrixXf> levels;
  // Appends one image (O(n) per call: fine for thousands; fill `levels` directly for
  // more). INVALID_ARGUMENT if its level count or lengths differ from the first image's.
  absl::Status Add(std::string id, const std::vector<Eigen::VectorXf>& features);
};

struct TreeOptions {
  // k_1..k_{n-1}: clusters per node at each non-final level; paper example (9, 3).
  std::vector<int> clusters_per_level = {9, 3};
  int kmeans_iterations = 30;
  uint64_t seed = 1;  // k-means++ seeding; each node derives its own seed from this
  absl::Status Validate() const;
};

struct QueryOptions {
  // q_1..q_n: nearest centres kept at each non-final level, then images per leaf. A count
  // >= a node's child count keeps them all (q_2 = k_2: every lighting cluster). A level
  // whose count keeps all children needs no query feature (pass an empty vector).
  std::vector<int> counts = {2, 3, 1};
  // Leaf ranking distance: sum over levels l of leaf_weights[l] * ||f_l - q_l||^2. Empty =
  // the paper's: the last level only. Turntable matching also weights pose, so a match in
  // a wide pose cluster is the closest pose with a matching expression.
  std::vector<float> leaf_weights;
  // false: results in hierarchical order (best pose centre first, then lighting centre,
  // then leaf distance). true: all results sorted by leaf distance.
  bool sort_by_leaf_distance = false;
};

struct QueryMatch {
  int item = 0;              // index into ids()
  float leaf_distance = 0;   // the leaf ranking distance (squared)
  std::vector<int> path;     // child index taken at each non-final level (cluster ids)
};

class HierarchicalTree {
 public:
  struct Node {
    int depth = 0;               // 0 = root; leaves at depth num_levels - 1
    Eigen::VectorXf centre;      // in f_depth space (level depth-1); empty at the root
    std::vector<int> children;   // node indices (non-leaf)
    std::vector<int> items;      // image indices (leaf)
  };

  // INVALID_ARGUMENT for no images, mismatched sizes or non-finite features.
  static absl::StatusOr<HierarchicalTree> Build(TreeInput input, const TreeOptions& options,
                                                const CancelToken* cancel = nullptr,
                                                const ProgressFn& progress = {});

  // features: one vector per level (empty allowed where the count keeps all children).
  absl::StatusOr<std::vector<QueryMatch>> Query(const std::vector<Eigen::VectorXf>& features,
                                                const QueryOptions& options) const;

  int num_levels() const { return static_cast<int>(levels_.size()); }
  int num_items() const { return static_cast<int>(ids_.size()); }
  const std::vector<std::string>& ids() const { return ids_; }
  const std::vector<std::string>& level_names() const { return level_names_; }
  const std::vector<int>& clusters_per_level() const { return clusters_per_level_; }
  const Eigen::MatrixXf& level_features(int level) const { return levels_[level]; }
  const std::vector<Node>& nodes() const { return nodes_; }
  // Leaf node indices in depth-first order.
  std::vector<int> Leaves() const;

  // Serialization pieces (tree_io.cc) rebuild a tree from its parts; checks consistency.
  static absl::StatusOr<HierarchicalTree> FromParts(std::vector<std::string> level_names,
                                                    std::vector<int> clusters_per_level,
                                                    std::vector<std::string> ids,
                                                    std::vector<Eigen::MatrixXf> levels,
                                                    std::vector<Node> nodes);

 private:
  std::vector<std::string> level_names_;
  std::vector<int> clusters_per_level_;
  std::vector<std::string> ids_;
  std::vector<Eigen::MatrixXf> levels_;
  std::vector<Node> nodes_;  // nodes_[0] is the root
  // Per leaf node, per level: its items' features as one contiguous dim x m block and
  // their squared norms, so the flat search is one matrix-vector product per level:
  // ||x - q||^2 = ||x||^2 - 2 x.q + ||q||^2.
  struct LeafBlock {
    std::vector<Eigen::MatrixXf> features;
    std::vector<Eigen::VectorXf> squared_norms;
  };
  std::vector<LeafBlock> leaf_blocks_;  // indexed like nodes_ (empty for non-leaves)
  void IndexLeaves();
};

}  // namespace avatar::curation

#endif  // AVATAR_COMMON_CURATION_HIERARCHICAL_TREE_H_

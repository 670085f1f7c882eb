// Build and query of the hierarchical clustering tree (see hierarchical_tree.h).
#include "common/curation/hierarchical_tree.h"

#include <algorithm>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "common/curation/kmeans.h"

namespace avatar::curation {
namespace {

// SplitMix64: decorrelated per-node seeds from the tree seed.
uint64_t Mix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

}  // namespace

absl::Status TreeInput::Add(std::string id, const std::vector<Eigen::VectorXf>& features) {
  if (!ids.empty() && features.size() != levels.size()) {
    return absl::InvalidArgumentError(absl::StrCat("image '", id, "' has ", features.size(),
                                                   " feature levels, others have ", levels.size()));
  }
  if (ids.empty()) {
    levels.assign(features.size(), Eigen::MatrixXf());
    for (size_t l = 0; l < features.size(); ++l) levels[l].resize(features[l].size(), 0);
  }
  for (size_t l = 0; l < features.size(); ++l) {
    if (features[l].size() != levels[l].rows()) {
      return absl::InvalidArgumentError(absl::StrCat("image '", id, "': feature level ", l, " has length ",
                                                     features[l].size(), ", expected ", levels[l].rows()));
    }
  }
  for (size_t l = 0; l < features.size(); ++l) {
    const Eigen::Index n = levels[l].cols();
    levels[l].conservativeResize(Eigen::NoChange, n + 1);
    levels[l].col(n) = features[l];
  }
  ids.push_back(std::move(id));
  return absl::OkStatus();
}

absl::Status TreeOptions::Validate() const {
  for (int k : clusters_per_level) {
    if (k < 1) return absl::InvalidArgumentError("TreeOptions.clusters_per_level entries must be >= 1");
  }
  if (kmeans_iterations < 1) return absl::InvalidArgumentError("TreeOptions.kmeans_iterations must be >= 1");
  return absl::OkStatus();
}

absl::StatusOr<HierarchicalTree> HierarchicalTree::Build(TreeInput input, const TreeOptions& options,
                                                         const CancelToken* cancel,
                                                         const ProgressFn& progress) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const int n = static_cast<int>(input.ids.size());
  const int num_levels = static_cast<int>(input.levels.size());
  if (n == 0) return absl::InvalidArgumentError("cannot build a tree from 0 images");
  if (num_levels != static_cast<int>(options.clusters_per_level.size()) + 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tree has ", num_levels, " feature levels but ", options.clusters_per_level.size(),
        " cluster counts; need one count per level except the last"));
  }
  for (int l = 0; l < num_levels; ++l) {
    if (input.levels[l].cols() != n) {
      return absl::InvalidArgumentError(absl::StrCat("feature level ", l, " has ", input.levels[l].cols(),
                                                     " images, expected ", n,
                                                     " (every image needs the same feature lengths)"));
    }
    if (input.levels[l].rows() == 0) {
      return absl::InvalidArgumentError(absl::StrCat("feature level ", l, " has dimension 0"));
    }
    if (!input.levels[l].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("feature level ", l, " has non-finite values"));
    }
  }
  HierarchicalTree tree;
  tree.level_names_ = std::move(input.level_names);
  tree.level_names_.resize(num_levels);
  tree.clusters_per_level_ = options.clusters_per_level;
  tree.ids_ = std::move(input.ids);
  tree.levels_ = std::move(input.levels);

  Node root;
  root.items.resize(n);
  std::iota(root.items.begin(), root.items.end(), 0);
  tree.nodes_.push_back(std::move(root));
  // Breadth-first: split every node above the last level.
  for (size_t idx = 0; idx < tree.nodes_.size(); ++idx) {
    if (cancel != nullptr) {
      if (absl::Status s = cancel->Check(); !s.ok()) return s;
    }
    const int depth = tree.nodes_[idx].depth;
    if (depth >= num_levels - 1) continue;
    const std::vector<int> items = std::move(tree.nodes_[idx].items);
    tree.nodes_[idx].items.clear();
    const Eigen::MatrixXf& f = tree.levels_[depth];
    Eigen::MatrixXf pts(f.rows(), items.size());
    for (size_t j = 0; j < items.size(); ++j) pts.col(j) = f.col(items[j]);
    const KMeansResult km = KMeans(pts, options.clusters_per_level[depth], options.kmeans_iterations,
                                   Mix(options.seed ^ Mix(idx)));
    std::vector<int> child_of(km.centres.cols());
    for (int c = 0; c < km.centres.cols(); ++c) {
      Node child;
      child.depth = depth + 1;
      child.centre = km.centres.col(c);
      child_of[c] = static_cast<int>(tree.nodes_.size());
      tree.nodes_[idx].children.push_back(child_of[c]);
      tree.nodes_.push_back(std::move(child));
    }
    for (size_t j = 0; j < items.size(); ++j) tree.nodes_[child_of[km.assignment[j]]].items.push_back(items[j]);
    if (progress) progress(static_cast<double>(idx + 1) / tree.nodes_.size(), "clustering");
  }
  tree.IndexLeaves();
  return tree;
}

void HierarchicalTree::IndexLeaves() {
  leaf_blocks_.assign(nodes_.size(), LeafBlock());
  for (size_t i = 0; i < nodes_.size(); ++i) {
    if (!nodes_[i].children.empty()) continue;
    LeafBlock& b = leaf_blocks_[i];
    for (const Eigen::MatrixXf& level : levels_) {
      Eigen::MatrixXf m(level.rows(), nodes_[i].items.size());
      for (size_t j = 0; j < nodes_[i].items.size(); ++j) m.col(j) = level.col(nodes_[i].items[j]);
      b.squared_norms.push_back(m.colwise().squaredNorm().transpose());
      b.features.push_back(std::move(m));
    }
  }
}

std::vector<int> HierarchicalTree::Leaves() const {
  std::vector<int> out, stack = {0};
  while (!stack.empty()) {
    const int i = stack.back();
    stack.pop_back();
    if (nodes_[i].children.empty()) {
      out.push_back(i);
    } else {
      for (auto it = nodes_[i].children.rbegin(); it != nodes_[i].children.rend(); ++it) stack.push_back(*it);
    }
  }
  return out;
}

absl::StatusOr<std::vector<QueryMatch>> HierarchicalTree::Query(const std::vector<Eigen::VectorXf>& features,
                                                                const QueryOptions& options) const {
  const int L = num_levels();
  if (static_cast<int>(options.counts.size()) != L) {
    return absl::InvalidArgumentError(
        absl::StrCat("query has ", options.counts.size(), " counts, tree has ", L, " levels"));
  }
  if (static_cast<int>(features.size()) != L) {
    return absl::InvalidArgumentError(
        absl::StrCat("query has ", features.size(), " feature vectors, tree has ", L, " levels"));
  }
  if (!options.leaf_weights.empty() && static_cast<int>(options.leaf_weights.size()) != L) {
    return absl::InvalidArgumentError("QueryOptions.leaf_weights must be empty or one per level");
  }
  for (int l = 0; l < L; ++l) {
    if (options.counts[l] < 1) return absl::InvalidArgumentError("query counts must be >= 1");
    const bool needed = (l == L - 1) ? (options.leaf_weights.empty() || options.leaf_weights[l] != 0)
                                     : (!options.leaf_weights.empty() && options.leaf_weights[l] != 0);
    if (features[l].size() == 0) {
      if (needed) {
        return absl::InvalidArgumentError(absl::StrCat("query feature for level ", l, " (", level_names_[l],
                                                       ") is empty but the leaf ranking uses it"));
      }
      continue;
    }
    if (features[l].size() != levels_[l].rows()) {
      return absl::InvalidArgumentError(absl::StrCat("query feature for level ", l, " has length ",
                                                     features[l].size(), ", tree expects ",
                                                     levels_[l].rows()));
    }
  }
  std::vector<QueryMatch> out;
  std::vector<int> path;
  std::vector<std::pair<float, int>> order;
  // Depth-first in rank order, so results come out in hierarchical order.
  struct Frame {
    int node;
    std::vector<int> path;
  };
  std::vector<Frame> stack = {{0, {}}};
  while (!stack.empty()) {
    Frame fr = std::move(stack.back());
    stack.pop_back();
    const Node& node = nodes_[fr.node];
    const int level = node.depth;  // feature level used to rank this node's children/items
    if (!node.children.empty()) {
      if (features[level].size() == 0 && options.counts[level] < static_cast<int>(node.children.size())) {
        return absl::InvalidArgumentError(absl::StrCat(
            "query feature for level ", level, " (", level_names_[level], ") is empty but count ",
            options.counts[level], " < ", node.children.size(), " clusters needs it to choose"));
      }
      order.clear();
      for (size_t c = 0; c < node.children.size(); ++c) {
        const float d = features[level].size() == 0
                            ? static_cast<float>(c)
                            : (nodes_[node.children[c]].centre - features[level]).squaredNorm();
        order.push_back({d, static_cast<int>(c)});
      }
      const int keep = std::min<int>(options.counts[level], order.size());
      std::partial_sort(order.begin(), order.begin() + keep, order.end());
      for (int r = keep - 1; r >= 0; --r) {  // reversed: the best is popped first
        Frame child{node.children[order[r].second], fr.path};
        child.path.push_back(order[r].second);
        stack.push_back(std::move(child));
      }
      continue;
    }
    // Leaf: flat search.
    const int m = static_cast<int>(node.items.size());
    if (m == 0) continue;
    const LeafBlock& block = leaf_blocks_[fr.node];
    Eigen::VectorXf d = Eigen::VectorXf::Zero(m);
    for (int l = 0; l < L; ++l) {
      const float w = options.leaf_weights.empty() ? (l == L - 1 ? 1.0f : 0.0f) : options.leaf_weights[l];
      if (w == 0) continue;
      d.noalias() += w * (block.squared_norms[l] - 2.0f * block.features[l].transpose() * features[l]);
      d.array() += w * features[l].squaredNorm();
    }
    d = d.cwiseMax(0.0f);  // rounding of the expanded form can dip below 0 for equal vectors
    order.clear();
    for (int j = 0; j < m; ++j) order.push_back({d[j], j});
    const int keep = std::min(options.counts[L - 1], m);
    std::partial_sort(order.begin(), order.begin() + keep, order.end());
    for (int r = 0; r < keep; ++r) out.push_back({node.items[order[r].second], order[r].first, fr.path});
  }
  if (options.sort_by_leaf_distance) {
    std::stable_sort(out.begin(), out.end(),
                     [](const QueryMatch& a, const QueryMatch& b) { return a.leaf_distance < b.leaf_distance; });
  }
  return out;
}

absl::StatusOr<HierarchicalTree> HierarchicalTree::FromParts(std::vector<std::string> level_names,
                                                             std::vector<int> clusters_per_level,
                                                             std::vector<std::string> ids,
                                                             std::vector<Eigen::MatrixXf> levels,
                                                             std::vector<Node> nodes) {
  const int L = static_cast<int>(levels.size());
  const int n = static_cast<int>(ids.size());
  auto bad = [](const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat("corrupt k-d tree: ", what));
  };
  if (L < 1 || static_cast<int>(clusters_per_level.size()) != L - 1 || static_cast<int>(level_names.size()) != L) {
    return bad("level counts disagree");
  }
  for (const auto& m : levels) {
    if (m.cols() != n) return bad("feature matrix size disagrees with the id count");
  }
  if (nodes.empty() || nodes[0].depth != 0) return bad("no root node");
  std::vector<int> seen(n, 0);
  for (size_t i = 0; i < nodes.size(); ++i) {
    const Node& nd = nodes[i];
    if (nd.depth < 0 || nd.depth >= L) return bad("node depth out of range");
    if (nd.depth > 0 && nd.centre.size() != levels[nd.depth - 1].rows()) return bad("centre dimension");
    for (int c : nd.children) {
      if (c <= static_cast<int>(i) || c >= static_cast<int>(nodes.size()) || nodes[c].depth != nd.depth + 1) {
        return bad("child index");
      }
    }
    if (!nd.children.empty() && !nd.items.empty()) return bad("inner node with items");
    if (nd.children.empty() && nd.depth != L - 1 && !(i == 0 && n == 0)) return bad("leaf above the last level");
    for (int it : nd.items) {
      if (it < 0 || it >= n) return bad("item index");
      ++seen[it];
    }
  }
  for (int s : seen) {
    if (s != 1) return bad("each image must sit in exactly one leaf");
  }
  HierarchicalTree tree;
  tree.level_names_ = std::move(level_names);
  tree.clusters_per_level_ = std::move(clusters_per_level);
  tree.ids_ = std::move(ids);
  tree.levels_ = std::move(levels);
  tree.nodes_ = std::move(nodes);
  tree.IndexLeaves();
  return tree;
}

}  // namespace avatar::curation

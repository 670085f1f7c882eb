// Lloyd's k-means with k-means++ initialisation (Arthur & Vassilvitskii 2007).
#include "common/curation/kmeans.h"

#include <algorithm>
#include <limits>
#include <random>

namespace avatar::curation {
namespace {

// Nearest centre of each point; returns the squared distance in *d2.
void Assign(const Eigen::MatrixXf& points, const Eigen::MatrixXf& centres, std::vector<int>* assignment,
            std::vector<float>* d2) {
  const int n = static_cast<int>(points.cols());
  assignment->assign(n, 0);
  d2->assign(n, 0.0f);
  for (int i = 0; i < n; ++i) {
    float best = std::numeric_limits<float>::infinity();
    int arg = 0;
    for (int c = 0; c < centres.cols(); ++c) {
      const float d = (points.col(i) - centres.col(c)).squaredNorm();
      if (d < best) {
        best = d;
        arg = c;
      }
    }
    (*assignment)[i] = arg;
    (*d2)[i] = best;
  }
}

}  // namespace

KMeansResult KMeans(const Eigen::MatrixXf& points, int k, int max_iterations, uint64_t seed) {
  const int n = static_cast<int>(points.cols());
  const int dim = static_cast<int>(points.rows());
  KMeansResult out;
  if (n == 0 || k < 1) {
    out.centres.resize(dim, 0);
    return out;
  }
  std::mt19937_64 rng(seed);
  // k-means++: first centre uniform, then proportional to squared distance to the chosen.
  std::vector<int> chosen = {std::uniform_int_distribution<int>(0, n - 1)(rng)};
  std::vector<float> d2(n);
  for (int i = 0; i < n; ++i) d2[i] = (points.col(i) - points.col(chosen[0])).squaredNorm();
  while (static_cast<int>(chosen.size()) < k) {
    double total = 0;
    for (float d : d2) total += d;
    if (!(total > 0)) break;  // every point coincides with a centre: fewer distinct points than k
    double r = std::uniform_real_distribution<double>(0.0, total)(rng);
    int next = n - 1;
    for (int i = 0; i < n; ++i) {
      r -= d2[i];
      if (r <= 0 && d2[i] > 0) {
        next = i;
        break;
      }
    }
    if (d2[next] <= 0) break;
    chosen.push_back(next);
    for (int i = 0; i < n; ++i) d2[i] = std::min(d2[i], (points.col(i) - points.col(next)).squaredNorm());
  }
  Eigen::MatrixXf centres(dim, chosen.size());
  for (size_t c = 0; c < chosen.size(); ++c) centres.col(c) = points.col(chosen[c]);

  std::vector<int> assignment;
  for (int it = 0; it < std::max(1, max_iterations); ++it) {
    Assign(points, centres, &assignment, &d2);
    Eigen::MatrixXf sums = Eigen::MatrixXf::Zero(dim, centres.cols());
    std::vector<int> counts(centres.cols(), 0);
    for (int i = 0; i < n; ++i) {
      sums.col(assignment[i]) += points.col(i);
      ++counts[assignment[i]];
    }
    bool changed = false;
    for (int c = 0; c < centres.cols(); ++c) {
      if (counts[c] == 0) {
        // Empty cluster: move it to the point farthest from its centre (if that point is
        // not already exactly on a centre); otherwise it is dropped at the end.
        const int far = static_cast<int>(std::max_element(d2.begin(), d2.end()) - d2.begin());
        if (d2[far] > 0) {
          centres.col(c) = points.col(far);
          d2[far] = 0;
          changed = true;
        }
        continue;
      }
      const Eigen::VectorXf next = sums.col(c) / static_cast<float>(counts[c]);
      if ((next - centres.col(c)).squaredNorm() > 1e-12f) changed = true;
      centres.col(c) = next;
    }
    if (!changed) break;
  }
  Assign(points, centres, &assignment, &d2);
  // Drop empty clusters and renumber.
  std::vector<int> counts(centres.cols(), 0);
  for (int a : assignment) ++counts[a];
  std::vector<int> remap(centres.cols(), -1);
  int kept = 0;
  for (int c = 0; c < centres.cols(); ++c) {
    if (counts[c] > 0) remap[c] = kept++;
  }
  out.centres.resize(dim, kept);
  for (int c = 0; c < centres.cols(); ++c) {
    if (remap[c] >= 0) out.centres.col(remap[c]) = centres.col(c);
  }
  out.assignment.resize(n);
  for (int i = 0; i < n; ++i) out.assignment[i] = remap[assignment[i]];
  return out;
}

}  // namespace avatar::curation

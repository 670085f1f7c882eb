#include "common/deepfake/latent_analysis.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "absl/strings/str_cat.h"

namespace avatar::deepfake {
namespace {

// Squared distances between all rows of x and y via |x|^2 + |y|^2 - 2 x.y (one GEMM).
Eigen::MatrixXd SquaredDistances(const Latents& x, const Latents& y) {
  const Eigen::MatrixXd xd = x.cast<double>(), yd = y.cast<double>();
  Eigen::MatrixXd d = -2.0 * xd * yd.transpose();
  d.colwise() += xd.rowwise().squaredNorm();
  d.rowwise() += yd.rowwise().squaredNorm().transpose();
  return d.cwiseMax(0.0);
}

// Mean of the k smallest entries of row r, skipping column `skip` (-1 = none).
double MeanKSmallest(const Eigen::MatrixXd& d, Eigen::Index r, int k, Eigen::Index skip,
                     std::vector<double>& scratch) {
  scratch.clear();
  for (Eigen::Index c = 0; c < d.cols(); ++c) {
    if (c != skip) scratch.push_back(d(r, c));
  }
  std::nth_element(scratch.begin(), scratch.begin() + (k - 1), scratch.end());
  double sum = 0;
  for (int i = 0; i < k; ++i) sum += std::sqrt(scratch[i]);
  return sum / k;
}

double Median(std::vector<double> v) {
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  if (v.size() % 2 == 1) return v[mid];
  const double hi = v[mid];
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + mid));
}

}  // namespace

absl::StatusOr<CrossSetDistances> DistancesToSet(const Latents& from, const Latents& to,
                                                 int k) {
  if (from.cols() != to.cols()) {
    return absl::InvalidArgumentError(absl::StrCat("latent sets have different widths: ",
                                                   from.cols(), " vs ", to.cols()));
  }
  if (to.rows() < 2 || k < 1 || k > to.rows() - 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("k must be in [1, rows(to) - 1] with rows(to) >= 2; got k = ", k,
                     " for a reference set of ", to.rows(), " samples"));
  }
  CrossSetDistances out;
  std::vector<double> scratch;
  const Eigen::MatrixXd cross = SquaredDistances(from, to);
  out.knn_distance.resize(from.rows());
  for (Eigen::Index r = 0; r < from.rows(); ++r) {
    out.knn_distance[r] = MeanKSmallest(cross, r, k, -1, scratch);
  }
  const Eigen::MatrixXd within = SquaredDistances(to, to);
  std::vector<double> spacing(to.rows());
  for (Eigen::Index r = 0; r < to.rows(); ++r) {
    spacing[r] = MeanKSmallest(within, r, k, r, scratch);
  }
  out.to_median_spacing = Median(spacing);
  const double denom = out.to_median_spacing > 0 ? out.to_median_spacing : 1.0;
  out.outlier_score.resize(from.rows());
  for (size_t i = 0; i < out.knn_distance.size(); ++i) {
    out.outlier_score[i] = out.knn_distance[i] / denom;
  }
  return out;
}

absl::StatusOr<std::vector<int>> SelectFarthest(const std::vector<double>& scores,
                                                double percent) {
  if (!(percent >= 0 && percent <= 100)) {
    return absl::InvalidArgumentError(
        absl::StrCat("percent must be in [0, 100], got ", percent));
  }
  std::vector<int> order(scores.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int x, int y) { return scores[x] > scores[y]; });
  const size_t count = static_cast<size_t>(std::llround(percent / 100.0 * scores.size()));
  order.resize(std::min(count, order.size()));
  return order;
}

absl::StatusOr<LatentAnalysis> AnalyzeLatents(const Latents& a, const Latents& b, int k,
                                              double percent) {
  LatentAnalysis out;
  absl::StatusOr<CrossSetDistances> ab = DistancesToSet(a, b, k);
  if (!ab.ok()) return ab.status();
  absl::StatusOr<CrossSetDistances> ba = DistancesToSet(b, a, k);
  if (!ba.ok()) return ba.status();
  out.a_to_b = *std::move(ab);
  out.b_to_a = *std::move(ba);
  absl::StatusOr<std::vector<int>> fa = SelectFarthest(out.a_to_b.outlier_score, percent);
  if (!fa.ok()) return fa.status();
  absl::StatusOr<std::vector<int>> fb = SelectFarthest(out.b_to_a.outlier_score, percent);
  if (!fb.ok()) return fb.status();
  out.a_farthest_from_b = *std::move(fa);
  out.b_farthest_from_a = *std::move(fb);
  return out;
}

}  // namespace avatar::deepfake

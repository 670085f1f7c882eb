// GatherTexture: one nanoflann k-d tree per chart in texel units, rows shared among threads.
#include "common/texture/gather.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <memory>
#include <thread>
#include <vector>

#include <nanoflann.hpp>

#include "absl/strings/str_cat.h"

namespace avatar::texture {
namespace {

// Photon positions of one chart in texel units (texel (i, j)'s centre at (i, j)).
struct ChartCloud {
  std::vector<float> xy;     // 2 per point
  std::vector<uint32_t> id;  // index into PhotonMap::photons
  size_t kdtree_get_point_count() const { return id.size(); }
  float kdtree_get_pt(size_t i, size_t dim) const { return xy[2 * i + dim]; }
  template <class BBOX>
  bool kdtree_get_bbox(BBOX&) const { return false; }
};

using ChartTree = nanoflann::KDTreeSingleIndexAdaptor<
    nanoflann::L2_Simple_Adaptor<float, ChartCloud>, ChartCloud, 2, uint32_t>;

}  // namespace

absl::Status GatherOptions::Validate() const {
  if (size < 1 || size > 16384) {
    return absl::InvalidArgumentError(absl::StrCat("GatherOptions.size must be in [1, 16384], got ", size));
  }
  if (k < 1 || k > 1024) {
    return absl::InvalidArgumentError(absl::StrCat("GatherOptions.k must be in [1, 1024], got ", k));
  }
  if (!(max_radius_texels > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("GatherOptions.max_radius_texels must be > 0, got ", max_radius_texels));
  }
  if (!(idw_epsilon_texels > 0) || !std::isfinite(idw_epsilon_texels)) {
    return absl::InvalidArgumentError(
        absl::StrCat("GatherOptions.idw_epsilon_texels must be finite and > 0, got ", idw_epsilon_texels));
  }
  if (!(min_radius_texels > 0) || !std::isfinite(min_radius_texels)) {
    return absl::InvalidArgumentError(
        absl::StrCat("GatherOptions.min_radius_texels must be finite and > 0, got ", min_radius_texels));
  }
  if (num_threads < 0) {
    return absl::InvalidArgumentError(absl::StrCat("GatherOptions.num_threads must be >= 0, got ", num_threads));
  }
  return absl::OkStatus();
}

absl::Status ValidateEstimate(const TextureEstimate& e, const char* what) {
  if (e.color.type() != CV_32FC3 || e.color.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": colour must be a non-empty CV_32FC3"));
  }
  if (e.confidence.type() != CV_32FC1 || e.confidence.size() != e.color.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        what, ": confidence must be CV_32F of the colour's size (", e.color.cols, "x", e.color.rows, ")"));
  }
  return absl::OkStatus();
}

absl::StatusOr<TextureEstimate> GatherTexture(const PhotonMap& photons, const cv::Mat& texel_chart,
                                              const GatherOptions& options,
                                              const CancelToken* cancel,
                                              const ProgressFn& progress) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (photons.empty()) {
    return absl::InvalidArgumentError("GatherTexture: the photon map is empty (no view added a valid pixel)");
  }
  if (texel_chart.type() != CV_8UC1) {
    return absl::InvalidArgumentError("GatherTexture: texel_chart must be CV_8U (chart id per texel)");
  }
  if (texel_chart.rows != options.size || texel_chart.cols != options.size) {
    return absl::InvalidArgumentError(absl::StrCat(
        "GatherTexture: texel_chart is ", texel_chart.cols, "x", texel_chart.rows,
        " but GatherOptions.size is ", options.size));
  }
  const int n = options.size;
  const float scale = static_cast<float>(n);

  // Clouds and trees per chart.
  std::array<ChartCloud, 256> clouds;
  for (size_t i = 0; i < photons.photons.size(); ++i) {
    const Photon& p = photons.photons[i];
    if (p.chart == kNoChart) continue;
    ChartCloud& c = clouds[p.chart];
    c.xy.push_back(p.uv.x() * scale - 0.5f);
    c.xy.push_back(p.uv.y() * scale - 0.5f);
    c.id.push_back(static_cast<uint32_t>(i));
  }
  std::array<std::unique_ptr<ChartTree>, 256> trees;
  try {
    for (int c = 0; c < kNoChart; ++c) {
      if (clouds[c].id.empty()) continue;
      trees[c] = std::make_unique<ChartTree>(2, clouds[c], nanoflann::KDTreeSingleIndexAdaptorParams(10));
    }
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("GatherTexture: building the k-d trees failed: ", e.what()));
  }
  if (cancel && cancel->cancelled()) return absl::CancelledError("GatherTexture cancelled");

  TextureEstimate out;
  out.color = cv::Mat::zeros(n, n, CV_32FC3);
  out.confidence = cv::Mat::zeros(n, n, CV_32FC1);

  const float max_r2 = options.max_radius_texels * options.max_radius_texels;
  std::atomic<int> next_row{0}, rows_done{0};
  std::atomic<bool> stop{false};
  auto worker = [&](bool reports) {
    std::vector<uint32_t> idx(options.k);
    std::vector<float> d2(options.k);
    int last_reported = -1;
    for (int y = next_row.fetch_add(1); y < n && !stop.load(std::memory_order_relaxed);
         y = next_row.fetch_add(1)) {
      if (cancel && cancel->cancelled()) {
        stop = true;
        break;
      }
      const uint8_t* chart_row = texel_chart.ptr<uint8_t>(y);
      float* col_row = out.color.ptr<float>(y);
      float* conf_row = out.confidence.ptr<float>(y);
      for (int x = 0; x < n; ++x) {
        const uint8_t c = chart_row[x];
        if (c == kNoChart || !trees[c]) continue;
        const float q[2] = {static_cast<float>(x), static_cast<float>(y)};
        const size_t k = std::min<size_t>(options.k, clouds[c].id.size());
        const size_t found = trees[c]->knnSearch(q, k, idx.data(), d2.data());
        if (found == 0) continue;
        const float r2 = d2[found - 1];  // results are sorted by distance
        if (r2 > max_r2) continue;
        double sum_w = 0, acc[3] = {0, 0, 0};
        for (size_t j = 0; j < found; ++j) {
          const Photon& p = photons.photons[clouds[c].id[idx[j]]];
          const double w = p.weight / (std::sqrt(d2[j]) + options.idw_epsilon_texels);
          sum_w += w;
          for (int ch = 0; ch < 3; ++ch) acc[ch] += w * p.color[ch];
        }
        for (int ch = 0; ch < 3; ++ch) col_row[3 * x + ch] = static_cast<float>(acc[ch] / sum_w);
        conf_row[x] = 1.f / std::max(std::sqrt(r2), options.min_radius_texels);
      }
      const int done = rows_done.fetch_add(1) + 1;
      if (reports && progress) {
        const int pct = static_cast<int>(100LL * done / n);
        if (pct != last_reported) {
          last_reported = pct;
          progress(static_cast<double>(done) / n, "gathering photons into texels");
        }
      }
    }
  };
  int threads = options.num_threads > 0 ? options.num_threads
                                        : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::clamp(threads, 1, n);
  std::vector<std::thread> pool;
  try {
    for (int t = 1; t < threads; ++t) pool.emplace_back(worker, false);
  } catch (const std::system_error& e) {
    stop = true;
    for (auto& t : pool) t.join();
    return absl::UnavailableError(absl::StrCat("GatherTexture: could not start threads: ", e.what()));
  }
  worker(true);
  for (auto& t : pool) t.join();
  if (cancel && cancel->cancelled()) return absl::CancelledError("GatherTexture cancelled");
  return out;
}

absl::Status MergeOptions::Validate() const {
  if (!(confidence_power > 0) || !std::isfinite(confidence_power)) {
    return absl::InvalidArgumentError(
        absl::StrCat("MergeOptions.confidence_power must be finite and > 0, got ", confidence_power));
  }
  return absl::OkStatus();
}

absl::StatusOr<TextureEstimate> MergeByConfidence(const TextureEstimate& a,
                                                  const TextureEstimate& b,
                                                  const MergeOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (absl::Status s = ValidateEstimate(a, "MergeByConfidence (a)"); !s.ok()) return s;
  if (absl::Status s = ValidateEstimate(b, "MergeByConfidence (b)"); !s.ok()) return s;
  if (a.color.size() != b.color.size()) {
    return absl::InvalidArgumentError(absl::StrCat("MergeByConfidence: sizes differ: ", a.color.cols,
                                                   "x", a.color.rows, " vs ", b.color.cols, "x",
                                                   b.color.rows));
  }
  TextureEstimate out;
  out.color = cv::Mat::zeros(a.color.size(), CV_32FC3);
  out.confidence = cv::Mat::zeros(a.color.size(), CV_32FC1);
  const bool linear = options.confidence_power == 1.f;
  for (int y = 0; y < a.color.rows; ++y) {
    const float* ca = a.confidence.ptr<float>(y);
    const float* cb = b.confidence.ptr<float>(y);
    const float* pa = a.color.ptr<float>(y);
    const float* pb = b.color.ptr<float>(y);
    float* po = out.color.ptr<float>(y);
    float* co = out.confidence.ptr<float>(y);
    for (int x = 0; x < a.color.cols; ++x) {
      // Non-positive or NaN confidence counts as no data.
      const float conf_a = ca[x] > 0 ? ca[x] : 0.f, conf_b = cb[x] > 0 ? cb[x] : 0.f;
      const float m = std::max(conf_a, conf_b);
      if (!(m > 0)) continue;
      // Normalised by the larger confidence so that pow() cannot overflow.
      const float wa = linear ? conf_a / m : std::pow(conf_a / m, options.confidence_power);
      const float wb = linear ? conf_b / m : std::pow(conf_b / m, options.confidence_power);
      const float sum = wa + wb;
      for (int ch = 0; ch < 3; ++ch) {
        // A side without data contributes nothing, even if its colour is NaN.
        const float va = wa > 0 ? wa * pa[3 * x + ch] : 0.f;
        const float vb = wb > 0 ? wb * pb[3 * x + ch] : 0.f;
        po[3 * x + ch] = (va + vb) / sum;
      }
      co[x] = m;
    }
  }
  return out;
}

}  // namespace avatar::texture

// Pull: 2x2 box-sum of premultiplied colour and weight per level, weights clamped to 1.
// Push: coarse-to-fine, a texel with weight w < 1 takes (1 - w) of the bilinearly
// upsampled coarser colour.
#include "common/texture/pull_push.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"

namespace avatar::texture {
namespace {

struct Level {
  int w = 0, h = 0;
  std::vector<float> rgbw;  // premultiplied r, g, b and weight per texel (after pull)
  float* at(int x, int y) { return &rgbw[(static_cast<size_t>(y) * w + x) * 4]; }
  const float* at(int x, int y) const { return &rgbw[(static_cast<size_t>(y) * w + x) * 4]; }
};

}  // namespace

absl::StatusOr<cv::Mat> PullPushFill(const cv::Mat& color, const cv::Mat& confidence_or_valid) {
  if (color.empty() || color.type() != CV_32FC3) {
    return absl::InvalidArgumentError("PullPushFill: colour must be a non-empty CV_32FC3");
  }
  const int mtype = confidence_or_valid.type();
  if (mtype != CV_32FC1 && mtype != CV_8UC1) {
    return absl::InvalidArgumentError("PullPushFill: confidence_or_valid must be CV_32F or CV_8U");
  }
  if (confidence_or_valid.size() != color.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "PullPushFill: size mismatch: colour ", color.cols, "x", color.rows,
        ", confidence_or_valid ", confidence_or_valid.cols, "x", confidence_or_valid.rows));
  }
  std::vector<Level> levels;
  levels.reserve(32);  // 2^31 texels per side at most: references below stay valid
  levels.emplace_back();
  Level& l0 = levels[0];
  l0.w = color.cols;
  l0.h = color.rows;
  l0.rgbw.assign(static_cast<size_t>(l0.w) * l0.h * 4, 0.f);
  size_t with_data = 0;
  for (int y = 0; y < l0.h; ++y) {
    const float* c = color.ptr<float>(y);
    for (int x = 0; x < l0.w; ++x) {
      const bool has = mtype == CV_8UC1 ? confidence_or_valid.ptr<uint8_t>(y)[x] != 0
                                        : confidence_or_valid.ptr<float>(y)[x] > 0;
      const float* p = c + 3 * x;
      if (!has || !std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) continue;
      float* o = l0.at(x, y);
      o[0] = p[0], o[1] = p[1], o[2] = p[2], o[3] = 1.f;
      ++with_data;
    }
  }
  if (with_data == 0) {
    return absl::InvalidArgumentError("PullPushFill: no texel has data (all confidences are 0)");
  }
  // Pull.
  while (levels.back().w > 1 || levels.back().h > 1) {
    const Level& f = levels.back();
    Level c;
    c.w = (f.w + 1) / 2;
    c.h = (f.h + 1) / 2;
    c.rgbw.assign(static_cast<size_t>(c.w) * c.h * 4, 0.f);
    for (int y = 0; y < c.h; ++y) {
      for (int x = 0; x < c.w; ++x) {
        float s[4] = {0, 0, 0, 0};
        for (int dy = 0; dy < 2; ++dy) {
          for (int dx = 0; dx < 2; ++dx) {
            const int fx = 2 * x + dx, fy = 2 * y + dy;
            if (fx >= f.w || fy >= f.h) continue;
            const float* p = f.at(fx, fy);
            for (int k = 0; k < 4; ++k) s[k] += p[k];
          }
        }
        float* o = c.at(x, y);
        // Clamp the weight to 1 (rescaling the colour) so coarse levels only fill holes.
        const float scale = s[3] > 1.f ? 1.f / s[3] : 1.f;
        for (int k = 0; k < 4; ++k) o[k] = s[k] * scale;
      }
    }
    levels.push_back(std::move(c));
  }
  // Push: turn each level into a full colour (weight 1) from the coarser one.
  {
    Level& top = levels.back();
    float* o = top.at(0, 0);
    for (int k = 0; k < 3; ++k) o[k] /= o[3];
    o[3] = 1.f;
  }
  for (int li = static_cast<int>(levels.size()) - 2; li >= 0; --li) {
    const Level& c = levels[li + 1];
    Level& f = levels[li];
    for (int y = 0; y < f.h; ++y) {
      // Fine texel centre in coarse texel units (coarse texel (i, j)'s centre at (i, j)).
      const float cy = std::clamp((y + 0.5f) * 0.5f - 0.5f, 0.f, static_cast<float>(c.h - 1));
      const int y0 = static_cast<int>(cy), y1 = std::min(y0 + 1, c.h - 1);
      const float ay = cy - y0;
      for (int x = 0; x < f.w; ++x) {
        float* o = f.at(x, y);
        if (o[3] >= 1.f) {
          for (int k = 0; k < 3; ++k) o[k] /= o[3];
          o[3] = 1.f;
          continue;
        }
        const float cx = std::clamp((x + 0.5f) * 0.5f - 0.5f, 0.f, static_cast<float>(c.w - 1));
        const int x0 = static_cast<int>(cx), x1 = std::min(x0 + 1, c.w - 1);
        const float ax = cx - x0;
        const float* p00 = c.at(x0, y0);
        const float* p10 = c.at(x1, y0);
        const float* p01 = c.at(x0, y1);
        const float* p11 = c.at(x1, y1);
        const float rest = 1.f - o[3];
        for (int k = 0; k < 3; ++k) {
          const float up = (1 - ay) * ((1 - ax) * p00[k] + ax * p10[k]) +
                           ay * ((1 - ax) * p01[k] + ax * p11[k]);
          o[k] = o[k] + rest * up;
        }
        o[3] = 1.f;
      }
    }
  }
  cv::Mat out(color.size(), CV_32FC3);
  for (int y = 0; y < l0.h; ++y) {
    float* po = out.ptr<float>(y);
    const float* pc = color.ptr<float>(y);
    for (int x = 0; x < l0.w; ++x) {
      const float* p = l0.at(x, y);
      // Data texels: copy the input bits so they are unchanged exactly.
      const bool has = mtype == CV_8UC1 ? confidence_or_valid.ptr<uint8_t>(y)[x] != 0
                                        : confidence_or_valid.ptr<float>(y)[x] > 0;
      const bool finite = std::isfinite(pc[3 * x]) && std::isfinite(pc[3 * x + 1]) &&
                          std::isfinite(pc[3 * x + 2]);
      for (int k = 0; k < 3; ++k) po[3 * x + k] = (has && finite) ? pc[3 * x + k] : p[k];
    }
  }
  return out;
}

}  // namespace avatar::texture

#include "common/deepfake/ops.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "opencv2/imgproc.hpp"

namespace avatar::deepfake {
namespace F = torch::nn::functional;
namespace {

// Any supported Mat -> 8-bit BGR, res x res.
absl::StatusOr<cv::Mat> ToBgr8(const cv::Mat& in, int res, absl::string_view what, size_t i) {
  if (in.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(what, "[", i, "] is empty"));
  }
  cv::Mat m = in;
  if (m.depth() == CV_32F || m.depth() == CV_64F) {
    m.convertTo(m, CV_8U, 255.0);
  } else if (m.depth() == CV_16U) {
    m.convertTo(m, CV_8U, 1.0 / 257.0);
  } else if (m.depth() != CV_8U) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, "[", i, "] has unsupported depth ", m.depth(), " (want 8-bit)"));
  }
  cv::Mat bgr;
  switch (m.channels()) {
    case 1: cv::cvtColor(m, bgr, cv::COLOR_GRAY2BGR); break;
    case 3: bgr = m; break;
    case 4: cv::cvtColor(m, bgr, cv::COLOR_BGRA2BGR); break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(what, "[", i, "] has ", m.channels(), " channels (want 1, 3 or 4)"));
  }
  if (bgr.rows != res || bgr.cols != res) {
    const bool shrink = bgr.rows > res || bgr.cols > res;
    cv::resize(bgr, bgr, cv::Size(res, res), 0, 0, shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  }
  return bgr;
}

torch::Tensor Uniform(torch::IntArrayRef shape, at::Generator& gen) {
  return torch::rand(shape, gen) * 2 - 1;
}

torch::Tensor Sample(const torch::Tensor& x, const torch::Tensor& grid, bool zeros) {
  // interpolation 0 = bilinear; padding 0 = zeros, 1 = border; align_corners = false.
  return torch::grid_sampler(x, grid, 0, zeros ? 0 : 1, false);
}

torch::Tensor PixelWeights(const torch::Tensor& mask, double outside_weight) {
  return outside_weight == 0 ? mask : mask + outside_weight * (1 - mask);
}

}  // namespace

absl::StatusOr<torch::Tensor> ImagesToTensor(const std::vector<cv::Mat>& images, int res,
                                             absl::string_view what) {
  const int64_t n = static_cast<int64_t>(images.size());
  torch::Tensor out = torch::empty({n, res, res, 3}, torch::kUInt8);
  for (int64_t i = 0; i < n; ++i) {
    absl::StatusOr<cv::Mat> bgr = ToBgr8(images[i], res, what, i);
    if (!bgr.ok()) return bgr.status();
    cv::Mat rgb(res, res, CV_8UC3, out[i].data_ptr<uint8_t>());
    cv::cvtColor(*bgr, rgb, cv::COLOR_BGR2RGB);
  }
  return out.permute({0, 3, 1, 2}).contiguous();
}

absl::StatusOr<torch::Tensor> MasksToTensor(const std::vector<cv::Mat>& masks, int res,
                                            absl::string_view what) {
  const int64_t n = static_cast<int64_t>(masks.size());
  torch::Tensor out = torch::empty({n, 1, res, res}, torch::kUInt8);
  for (int64_t i = 0; i < n; ++i) {
    const cv::Mat& m = masks[i];
    if (m.empty() || m.depth() != CV_8U) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, "[", i, "] must be a non-empty 8-bit mask"));
    }
    cv::Mat gray;
    if (m.channels() == 1) {
      gray = m;
    } else {
      cv::extractChannel(m, gray, 0);
    }
    cv::Mat binary = gray > 0;  // 0 / 255
    cv::Mat dst(res, res, CV_8UC1, out[i].data_ptr<uint8_t>());
    cv::resize(binary, dst, cv::Size(res, res), 0, 0, cv::INTER_LINEAR);
  }
  return out;
}

std::vector<cv::Mat> TensorToImages(const torch::Tensor& images) {
  torch::Tensor u8 = images.detach()
                         .clamp(0, 1)
                         .mul(255)
                         .round()
                         .to(torch::kUInt8)
                         .permute({0, 2, 3, 1})
                         .contiguous();
  std::vector<cv::Mat> out;
  const int h = static_cast<int>(u8.size(1)), w = static_cast<int>(u8.size(2));
  for (int64_t i = 0; i < u8.size(0); ++i) {
    cv::Mat rgb(h, w, CV_8UC3, u8[i].data_ptr<uint8_t>());
    cv::Mat bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    out.push_back(bgr);
  }
  return out;
}

Augmented Augment(const torch::Tensor& x, const torch::Tensor& masks,
                  const AugmentOptions& a, at::Generator& gen) {
  if (!a.enabled) return {x, x, masks};
  const int64_t n = x.size(0), h = x.size(2), w = x.size(3);
  const torch::Tensor ang = Uniform({n}, gen) * (a.rotation_deg * M_PI / 180.0);
  const torch::Tensor sc = 1 + Uniform({n}, gen) * a.scale;
  const torch::Tensor tx = Uniform({n}, gen) * a.shift;
  const torch::Tensor ty = Uniform({n}, gen) * a.shift;
  torch::Tensor flip = torch::ones({n});
  if (a.allow_flip) flip = torch::where(torch::rand({n}, gen) < 0.5, -flip, flip);
  const torch::Tensor cos = torch::cos(ang) / sc, sin = torch::sin(ang) / sc;
  // Output pixel (x, y) in [-1, 1]^2 samples the source at theta * (x, y, 1).
  const torch::Tensor theta = torch::stack(
      {torch::stack({cos * flip, -sin, tx}, 1), torch::stack({sin * flip, cos, ty}, 1)}, 1);
  const torch::Tensor grid = F::affine_grid(theta, {n, 3, h, w}, /*align_corners=*/false);
  torch::Tensor flow = Uniform({n, 2, a.warp_cells, a.warp_cells}, gen) * a.warp;
  flow = F::interpolate(flow, F::InterpolateFuncOptions()
                                  .size(std::vector<int64_t>{h, w})
                                  .mode(torch::kBilinear)
                                  .align_corners(false));
  const torch::Tensor grid_in = grid + flow.permute({0, 2, 3, 1});
  torch::Tensor target = Sample(x, grid, false);
  torch::Tensor input = Sample(x, grid_in, false);
  const torch::Tensor bright = Uniform({n, 1, 1, 1}, gen) * a.brightness;
  const torch::Tensor contrast = 1 + Uniform({n, 1, 1, 1}, gen) * a.contrast;
  const torch::Tensor gain = 1 + Uniform({n, 3, 1, 1}, gen) * a.channel_gain;
  auto jitter = [&](const torch::Tensor& t) {
    const torch::Tensor mean = t.mean({1, 2, 3}, /*keepdim=*/true);
    return ((t - mean) * contrast + mean + bright).mul(gain).clamp(0, 1);
  };
  Augmented out{jitter(input), jitter(target), torch::Tensor()};
  if (masks.defined()) out.mask = Sample(masks, grid, /*zeros=*/true);
  return out;
}

torch::Tensor MaskedL1(const torch::Tensor& pred, const torch::Tensor& target,
                       const torch::Tensor& mask, double outside_weight) {
  if (!mask.defined()) return (pred - target).abs().mean();
  const torch::Tensor wts = PixelWeights(mask, outside_weight);
  return ((pred - target).abs() * wts).sum() / (wts.sum() * pred.size(1) + 1e-6);
}

torch::Tensor MaskedDssim(const torch::Tensor& pred, const torch::Tensor& target,
                          const torch::Tensor& mask, double outside_weight, int window) {
  constexpr double kC1 = 0.01 * 0.01, kC2 = 0.03 * 0.03;
  auto pool = [window](const torch::Tensor& t) { return torch::avg_pool2d(t, window, 1, 0); };
  const torch::Tensor mx = pool(pred), my = pool(target);
  const torch::Tensor sxx = pool(pred * pred) - mx * mx;
  const torch::Tensor syy = pool(target * target) - my * my;
  const torch::Tensor sxy = pool(pred * target) - mx * my;
  const torch::Tensor ssim = ((2 * mx * my + kC1) * (2 * sxy + kC2)) /
                             ((mx * mx + my * my + kC1) * (sxx + syy + kC2));
  const torch::Tensor dssim = (1 - ssim) / 2;
  if (!mask.defined()) return dssim.mean();
  const torch::Tensor wts = pool(PixelWeights(mask, outside_weight));
  return (dssim * wts).sum() / (wts.sum() * pred.size(1) + 1e-6);
}

torch::Tensor GanDistance(const torch::Tensor& x, double value, GanNorm norm) {
  const torch::Tensor d = value == 0 ? x : value - x;
  return norm == GanNorm::kL1 ? d.abs().mean() : d.pow(2).mean();
}

torch::Tensor DiscriminatorObjective(const torch::Tensor& d_fake, const torch::Tensor& d_real,
                                     GanNorm norm) {
  return GanDistance(d_fake, 0, norm) + GanDistance(d_real, 1, norm);
}

cv::Mat PreviewGrid(const std::vector<torch::Tensor>& rows) {
  std::vector<torch::Tensor> strips;
  for (const torch::Tensor& r : rows) {
    const int64_t n = r.size(0), h = r.size(2), w = r.size(3);
    strips.push_back(r.detach().permute({2, 0, 3, 1}).reshape({h, n * w, 3}));
  }
  const torch::Tensor grid =
      torch::cat(strips, 0).clamp(0, 1).mul(255).round().to(torch::kUInt8).contiguous();
  cv::Mat rgb(static_cast<int>(grid.size(0)), static_cast<int>(grid.size(1)), CV_8UC3,
              grid.data_ptr<uint8_t>());
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

}  // namespace avatar::deepfake

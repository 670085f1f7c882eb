// MaskedPsnr / MaskedSsim on OpenCV images.
#include "common/texture/image_metrics.h"

#include <cmath>
#include <limits>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"

namespace avatar::texture {
namespace {

// Checks the inputs; returns the peak value and the effective mask.
absl::StatusOr<double> CheckInputs(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask,
                                   const char* what, cv::Mat* mask_out) {
  if (a.empty() || b.empty()) return absl::InvalidArgumentError(absl::StrCat(what, ": empty image"));
  if (a.size() != b.size() || a.type() != b.type()) {
    return absl::InvalidArgumentError(absl::StrCat(
        what, ": images differ in size or type (", a.cols, "x", a.rows, " type ", a.type(), " vs ",
        b.cols, "x", b.rows, " type ", b.type(), ")"));
  }
  const int depth = a.depth();
  if ((depth != CV_8U && depth != CV_32F) || (a.channels() != 1 && a.channels() != 3)) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": images must be CV_8UC1/3 or CV_32FC1/3"));
  }
  if (mask.empty()) {
    *mask_out = cv::Mat(a.size(), CV_8UC1, cv::Scalar(1));
  } else {
    if (mask.type() != CV_8UC1 || mask.size() != a.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, ": mask must be CV_8U of the images' size (", a.cols, "x", a.rows, ")"));
    }
    *mask_out = mask;
  }
  if (cv::countNonZero(*mask_out) == 0) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": the mask selects no pixel"));
  }
  return depth == CV_8U ? 255.0 : 1.0;
}

}  // namespace

absl::StatusOr<double> MaskedPsnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat m;
  absl::StatusOr<double> peak = CheckInputs(a, b, mask, "MaskedPsnr", &m);
  if (!peak.ok()) return peak.status();
  cv::Mat da, db;
  a.convertTo(da, CV_64F);
  b.convertTo(db, CV_64F);
  const int ch = a.channels();
  double sum = 0;
  size_t count = 0;
  for (int y = 0; y < a.rows; ++y) {
    const double* pa = da.ptr<double>(y);
    const double* pb = db.ptr<double>(y);
    const uint8_t* pm = m.ptr<uint8_t>(y);
    for (int x = 0; x < a.cols; ++x) {
      if (!pm[x]) continue;
      for (int c = 0; c < ch; ++c) {
        const double d = pa[x * ch + c] - pb[x * ch + c];
        sum += d * d;
      }
      count += ch;
    }
  }
  const double mse = sum / count;
  if (mse == 0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(*peak * *peak / mse);
}

absl::StatusOr<double> MaskedSsim(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat m;
  absl::StatusOr<double> peak = CheckInputs(a, b, mask, "MaskedSsim", &m);
  if (!peak.ok()) return peak.status();
  const double c1 = (0.01 * *peak) * (0.01 * *peak), c2 = (0.03 * *peak) * (0.03 * *peak);
  std::vector<cv::Mat> ca, cb;
  try {
    cv::Mat da, db;
    a.convertTo(da, CV_64F);
    b.convertTo(db, CV_64F);
    cv::split(da, ca);
    cv::split(db, cb);
    const cv::Size win(11, 11);
    constexpr double kSigma = 1.5;
    // Windows are restricted to masked pixels (normalised convolution): local statistics are
    // G*(m f) / G*m, so pixels outside the mask never enter the score.
    cv::Mat m64;
    cv::Mat(m != 0).convertTo(m64, CV_64F, 1.0 / 255);
    auto blur = [&](const cv::Mat& in) {
      cv::Mat o;
      cv::GaussianBlur(in, o, win, kSigma, kSigma, cv::BORDER_REFLECT);
      return o;
    };
    cv::Mat norm = blur(m64);
    norm = cv::max(norm, 1e-12);
    auto local = [&](const cv::Mat& f) {
      cv::Mat o;
      cv::divide(blur(f.mul(m64)), norm, o);
      return o;
    };
    cv::Mat ssim_sum = cv::Mat::zeros(a.size(), CV_64F);
    for (size_t c = 0; c < ca.size(); ++c) {
      const cv::Mat& x = ca[c];
      const cv::Mat& y = cb[c];
      const cv::Mat mx = local(x), my = local(y);
      const cv::Mat mx2 = mx.mul(mx), my2 = my.mul(my), mxy = mx.mul(my);
      const cv::Mat sxx = local(x.mul(x)) - mx2;
      const cv::Mat syy = local(y.mul(y)) - my2;
      const cv::Mat sxy = local(x.mul(y)) - mxy;
      cv::Mat num = (2 * mxy + c1).mul(2 * sxy + c2);
      cv::Mat den = (mx2 + my2 + c1).mul(sxx + syy + c2);
      cv::Mat s;
      cv::divide(num, den, s);
      ssim_sum += s;
    }
    ssim_sum /= static_cast<double>(ca.size());
    return cv::mean(ssim_sum, m)[0];
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("MaskedSsim: OpenCV failed: ", e.what()));
  }
}

}  // namespace avatar::texture

// Photon map builder: validation, mask erosion and the per-pixel photon emission.
#include "common/texture/photon_map.h"

#include <cmath>
#include <string>

#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"

namespace avatar::texture {
namespace {

std::string SizeStr(const cv::Mat& m) { return absl::StrCat(m.cols, "x", m.rows); }

// Valid pixels after erosion: the overall mask and, optionally, each chart on its own.
cv::Mat UsableMask(const cv::Mat& valid, const cv::Mat& chart, const ViewWeighting& w) {
  cv::Mat usable = (valid != 0) & (chart != kNoChart);
  if (w.erode_px <= 0) return usable;
  const cv::Mat kernel =
      cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * w.erode_px + 1, 2 * w.erode_px + 1));
  if (!w.erode_chart_borders) {
    cv::erode(usable, usable, kernel);
    return usable;
  }
  double max_chart = 0;
  cv::minMaxLoc(chart, nullptr, &max_chart, nullptr, nullptr, usable);
  cv::Mat out = cv::Mat::zeros(usable.size(), CV_8U);
  for (int c = 0; c <= static_cast<int>(max_chart) && c < kNoChart; ++c) {
    cv::Mat mc = usable & (chart == c);
    if (cv::countNonZero(mc) == 0) continue;
    cv::erode(mc, mc, kernel);
    out |= mc;
  }
  return out;
}

}  // namespace

absl::Status ViewWeighting::Validate() const {
  if (!(view_weight > 0) || !std::isfinite(view_weight)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ViewWeighting.view_weight must be finite and > 0, got ", view_weight));
  }
  if (erode_px < 0 || erode_px > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat("ViewWeighting.erode_px must be in [0, 64], got ", erode_px));
  }
  if (!pixel_weight.empty() && pixel_weight.type() != CV_32FC1) {
    return absl::InvalidArgumentError(
        "ViewWeighting.pixel_weight must be CV_32F (one float per pixel) or empty");
  }
  return absl::OkStatus();
}

absl::StatusOr<int64_t> PhotonMapBuilder::AddView(const cv::Mat& color, const cv::Mat& uv,
                                                  const cv::Mat& valid, const cv::Mat& chart,
                                                  const ViewWeighting& weighting) {
  if (absl::Status s = weighting.Validate(); !s.ok()) return s;
  if (color.empty()) return absl::InvalidArgumentError("AddView: colour image is empty");
  if (color.type() != CV_8UC3 && color.type() != CV_32FC3) {
    return absl::InvalidArgumentError(
        "AddView: colour must be CV_8UC3 (BGR) or CV_32FC3, got type " +
        std::to_string(color.type()));
  }
  if (uv.type() != CV_32FC2) {
    return absl::InvalidArgumentError("AddView: uv must be CV_32FC2 (glTF u, v per pixel)");
  }
  if (valid.type() != CV_8UC1) return absl::InvalidArgumentError("AddView: valid must be CV_8U");
  if (chart.type() != CV_8UC1) return absl::InvalidArgumentError("AddView: chart must be CV_8U");
  const cv::Size size = color.size();
  if (uv.size() != size || valid.size() != size || chart.size() != size ||
      (!weighting.pixel_weight.empty() && weighting.pixel_weight.size() != size)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "AddView: size mismatch: colour ", SizeStr(color), ", uv ", SizeStr(uv), ", valid ",
        SizeStr(valid), ", chart ", SizeStr(chart),
        weighting.pixel_weight.empty() ? "" : ", pixel_weight " + SizeStr(weighting.pixel_weight)));
  }
  cv::Mat usable;
  try {
    usable = UsableMask(valid, chart, weighting);
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("AddView: OpenCV failed eroding the mask: ", e.what()));
  }
  const bool is_u8 = color.type() == CV_8UC3;
  const int64_t before = static_cast<int64_t>(map_.photons.size());
  map_.photons.reserve(map_.photons.size() + cv::countNonZero(usable));
  for (int y = 0; y < size.height; ++y) {
    const uint8_t* m = usable.ptr<uint8_t>(y);
    const uint8_t* ch = chart.ptr<uint8_t>(y);
    const float* puv = uv.ptr<float>(y);
    const float* pw = weighting.pixel_weight.empty() ? nullptr : weighting.pixel_weight.ptr<float>(y);
    for (int x = 0; x < size.width; ++x) {
      if (!m[x]) continue;
      Photon p;
      p.weight = weighting.view_weight * (pw ? pw[x] : 1.f);
      if (!(p.weight > 0) || !std::isfinite(p.weight)) continue;
      p.uv = {puv[2 * x], puv[2 * x + 1]};
      if (!std::isfinite(p.uv.x()) || !std::isfinite(p.uv.y())) continue;
      if (is_u8) {
        const uint8_t* c = color.ptr<uint8_t>(y) + 3 * x;
        p.color = Eigen::Vector3f(c[0], c[1], c[2]) / 255.f;
      } else {
        const float* c = color.ptr<float>(y) + 3 * x;
        p.color = {c[0], c[1], c[2]};
        if (!p.color.allFinite()) continue;
      }
      p.chart = ch[x];
      map_.photons.push_back(p);
    }
  }
  return static_cast<int64_t>(map_.photons.size()) - before;
}

absl::Status PhotonMapBuilder::AddPhoton(const Photon& photon) {
  if (!(photon.weight > 0) || !std::isfinite(photon.weight)) {
    return absl::InvalidArgumentError(
        absl::StrCat("AddPhoton: weight must be finite and > 0, got ", photon.weight));
  }
  if (photon.chart == kNoChart) return absl::InvalidArgumentError("AddPhoton: chart is kNoChart");
  if (!photon.uv.allFinite() || !photon.color.allFinite()) {
    return absl::InvalidArgumentError("AddPhoton: uv and colour must be finite");
  }
  map_.photons.push_back(photon);
  return absl::OkStatus();
}

PhotonMap PhotonMapBuilder::Release() {
  PhotonMap out = std::move(map_);
  map_ = PhotonMap();
  return out;
}

absl::StatusOr<cv::Mat> ChartImageFromTriangleIds(const cv::Mat& triangle_id,
                                                  const std::vector<uint8_t>& chart_of_triangle) {
  if (triangle_id.type() != CV_32SC1) {
    return absl::InvalidArgumentError("ChartImageFromTriangleIds: triangle ids must be CV_32S");
  }
  cv::Mat out(triangle_id.size(), CV_8UC1, cv::Scalar(kNoChart));
  const int n = static_cast<int>(chart_of_triangle.size());
  for (int y = 0; y < triangle_id.rows; ++y) {
    const int32_t* t = triangle_id.ptr<int32_t>(y);
    uint8_t* o = out.ptr<uint8_t>(y);
    for (int x = 0; x < triangle_id.cols; ++x) {
      if (t[x] < 0) continue;
      if (t[x] >= n) {
        return absl::InvalidArgumentError(absl::StrCat(
            "ChartImageFromTriangleIds: triangle id ", t[x], " at (", x, ", ", y,
            ") is out of range: chart_of_triangle has ", n, " entries (wrong mesh?)"));
      }
      o[x] = chart_of_triangle[t[x]];
    }
  }
  return out;
}

}  // namespace avatar::texture

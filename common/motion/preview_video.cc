#include "common/motion/preview_video.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/head/head_mesh.h"
#include "common/render/renderer.h"
#include "common/util/status_macros.h"

namespace avatar::motion {
namespace {

int EvenWidth(int w, int h, int panel_height) {
  const int scaled = static_cast<int>(std::lround(static_cast<double>(w) * panel_height / h));
  return std::max(2, scaled + (scaled & 1));
}

uint8_t SrgbByte(float linear) {
  const float c = std::clamp(linear, 0.f, 1.f);
  const float s = c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.f / 2.4f) - 0.055f;
  return static_cast<uint8_t>(std::lround(s * 255.f));
}

cv::Vec3b RegionBgr(uint8_t label) {
  if (label >= head::kNumRegions) return {255, 255, 255};
  const auto rgb = head::RegionColor(static_cast<head::Region>(label));
  return {rgb[2], rgb[1], rgb[0]};
}

void FaceLost(cv::Mat* panel) {
  *panel *= 0.4;  // dim what is under the label
  const std::string text = "face lost";
  const double scale = panel->rows / 256.0;
  int baseline = 0;
  const cv::Size size = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale, 2, &baseline);
  const cv::Point at((panel->cols - size.width) / 2, (panel->rows + size.height) / 2);
  cv::putText(*panel, text, at, cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(40, 40, 255), 2,
              cv::LINE_AA);
}

// Input with region colours blended in and 1-pixel region boundaries drawn in the colour of
// the region on the face side.
void DrawSegmentation(const render::ImageU8& labels, float alpha, cv::Mat* panel) {
  const cv::Mat src(labels.height, labels.width, CV_8UC1,
                    const_cast<uint8_t*>(labels.data.data()));
  cv::Mat lab;
  cv::resize(src, lab, panel->size(), 0, 0, cv::INTER_NEAREST);
  for (int y = 0; y < lab.rows; ++y) {
    for (int x = 0; x < lab.cols; ++x) {
      const uint8_t l = lab.at<uint8_t>(y, x);
      if (l == render::kBackgroundLabel) continue;
      cv::Vec3b& p = panel->at<cv::Vec3b>(y, x);
      const cv::Vec3b c = RegionBgr(l);
      for (int k = 0; k < 3; ++k) {
        p[k] = static_cast<uint8_t>(std::lround((1 - alpha) * p[k] + alpha * c[k]));
      }
    }
  }
  for (int y = 0; y < lab.rows; ++y) {
    for (int x = 0; x < lab.cols; ++x) {
      const uint8_t l = lab.at<uint8_t>(y, x);
      const uint8_t r = x + 1 < lab.cols ? lab.at<uint8_t>(y, x + 1) : l;
      const uint8_t d = y + 1 < lab.rows ? lab.at<uint8_t>(y + 1, x) : l;
      if (l == r && l == d) continue;
      const uint8_t other = l != r ? r : d;
      panel->at<cv::Vec3b>(y, x) =
          RegionBgr(l != render::kBackgroundLabel ? l : other);
    }
  }
}

}  // namespace

absl::Status PreviewOptions::Validate() const {
  if (!std::isfinite(fps) || fps <= 0 || fps > 1000) {
    return absl::InvalidArgumentError(absl::StrFormat("preview fps must be in (0, 1000], got %g", fps));
  }
  if (panel_height < 16 || panel_height > 2160 || panel_height % 2 != 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "preview panel_height must be even and in 16..2160, got %d", panel_height));
  }
  if (fourcc.size() != 4 || (!fallback_fourcc.empty() && fallback_fourcc.size() != 4)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "preview fourcc must have 4 characters, got \"", fourcc, "\" (fallback \"",
        fallback_fourcc, "\")"));
  }
  if (!(overlay_alpha >= 0 && overlay_alpha <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("preview overlay_alpha must be in [0, 1], got %g", overlay_alpha));
  }
  return absl::OkStatus();
}

absl::StatusOr<cv::Mat> ComposePreviewFrame(const PreviewFrame& f, const PreviewOptions& o,
                                            int input_width, int avatar_width) {
  RETURN_IF_ERROR(o.Validate());
  if (f.input_bgr.empty() || f.input_bgr.type() != CV_8UC3) {
    return absl::InvalidArgumentError(
        "preview input frame must be a non-empty 8-bit 3-channel (BGR) image");
  }
  if (f.face_found) {
    if (f.labels.empty() || f.labels.channels != 1) {
      return absl::InvalidArgumentError("preview frame with a face needs a 1-channel label image");
    }
    if (f.avatar.empty() || f.avatar.channels != 3) {
      return absl::InvalidArgumentError("preview frame with a face needs a 3-channel avatar render");
    }
  }
  const int h = o.panel_height;
  cv::Mat canvas(h, 2 * input_width + avatar_width, CV_8UC3, cv::Scalar(0, 0, 0));
  cv::Mat input = canvas(cv::Rect(0, 0, input_width, h));
  cv::Mat seg = canvas(cv::Rect(input_width, 0, input_width, h));
  cv::Mat avatar = canvas(cv::Rect(2 * input_width, 0, avatar_width, h));
  try {
    cv::resize(f.input_bgr, input, input.size(), 0, 0, cv::INTER_AREA);
    input.copyTo(seg);
    if (!f.face_found) {
      FaceLost(&seg);
      avatar.setTo(cv::Scalar(64, 64, 64));
      FaceLost(&avatar);
      return canvas;
    }
    DrawSegmentation(f.labels, o.overlay_alpha, &seg);
    cv::Mat render(f.avatar.height, f.avatar.width, CV_8UC3);
    for (int y = 0; y < f.avatar.height; ++y) {
      for (int x = 0; x < f.avatar.width; ++x) {
        const float* p = f.avatar.at(x, y);
        render.at<cv::Vec3b>(y, x) = {SrgbByte(p[2]), SrgbByte(p[1]), SrgbByte(p[0])};
      }
    }
    cv::resize(render, avatar, avatar.size(), 0, 0, cv::INTER_LINEAR);
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("composing the preview frame: ", e.what()));
  }
  return canvas;
}

PreviewVideoWriter::PreviewVideoWriter(std::string path, PreviewOptions options)
    : path_(std::move(path)), options_(std::move(options)) {}

PreviewVideoWriter::~PreviewVideoWriter() {
  if (!closed_) Close().IgnoreError();
}

absl::StatusOr<std::unique_ptr<PreviewVideoWriter>> PreviewVideoWriter::Open(
    const std::string& path, const PreviewOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  if (path.empty()) return absl::InvalidArgumentError("preview video path is empty");
  return std::unique_ptr<PreviewVideoWriter>(new PreviewVideoWriter(path, options));
}

absl::Status PreviewVideoWriter::Add(const PreviewFrame& frame) {
  if (closed_) return absl::FailedPreconditionError("PreviewVideoWriter is closed");
  if (frames_ == 0) {
    if (frame.input_bgr.empty()) {
      return absl::InvalidArgumentError("preview input frame must be a non-empty image");
    }
    input_width_ = EvenWidth(frame.input_bgr.cols, frame.input_bgr.rows, options_.panel_height);
    avatar_width_ = frame.face_found && !frame.avatar.empty()
                        ? EvenWidth(frame.avatar.width, frame.avatar.height, options_.panel_height)
                        : options_.panel_height;
  }
  ASSIGN_OR_RETURN(cv::Mat image,
                   ComposePreviewFrame(frame, options_, input_width_, avatar_width_));
  try {
    if (!writer_.isOpened()) {
      for (const std::string& c : {options_.fourcc, options_.fallback_fourcc}) {
        if (c.empty()) continue;
        writer_.open(path_, cv::CAP_FFMPEG, cv::VideoWriter::fourcc(c[0], c[1], c[2], c[3]),
                     options_.fps, image.size(), true);
        if (writer_.isOpened()) {
          fourcc_used_ = c;
          break;
        }
      }
      if (!writer_.isOpened()) {
        return absl::FailedPreconditionError(absl::StrCat(
            "cannot open a video writer for ", path_, " with fourcc '", options_.fourcc,
            "' or '", options_.fallback_fourcc,
            "': is the folder writable and does OpenCV's FFmpeg backend have the encoder?"));
      }
    }
    writer_.write(image);
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("writing preview frame ", frames_, ": ", e.what()));
  }
  ++frames_;
  return absl::OkStatus();
}

absl::Status PreviewVideoWriter::Close() {
  if (closed_) return absl::OkStatus();
  closed_ = true;
  try {
    writer_.release();
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("finalising ", path_, ": ", e.what()));
  }
  if (frames_ == 0) return absl::FailedPreconditionError("preview video has no frames");
  return absl::OkStatus();
}

}  // namespace avatar::motion

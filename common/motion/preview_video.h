// Review video of a capture: an MP4 whose frames are three panels side by side —
// the input frame | the input with the segmentation's region colours blended in and the
// region-boundary contours drawn | the avatar render — with "face lost" on frames where
// tracking failed. Written with OpenCV's VideoWriter (FFmpeg backend: H.264, else MPEG-4).
#ifndef AVATAR_COMMON_MOTION_PREVIEW_VIDEO_H_
#define AVATAR_COMMON_MOTION_PREVIEW_VIDEO_H_

#include <memory>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/render/image.h"

namespace avatar::motion {

struct PreviewOptions {
  double fps = 30;            // the clip's frame rate
  int panel_height = 256;     // every panel is scaled to this height (even, 16..2160)
  // H.264 plays in browsers; it needs an H.264 encoder (libx264) in OpenCV's FFmpeg. When the
  // writer cannot open with fourcc, fallback_fourcc (MPEG-4 part 2, always in FFmpeg) is
  // tried; empty: no fallback. fourcc_used() tells which one was taken.
  std::string fourcc = "avc1";
  std::string fallback_fourcc = "mp4v";
  float overlay_alpha = 0.35f;  // weight of the region colours over the input in panel 2
  absl::Status Validate() const;
};

struct PreviewFrame {
  cv::Mat input_bgr;  // 8-bit, 3 channels, any size (the first frame fixes the panel widths)
  bool face_found = true;
  // When face_found: the region label image (head::Region, render::kBackgroundLabel outside)
  // aligned with the input (same field of view; any resolution, resized nearest), and the
  // avatar's colour render (3 channels, linear RGB; shown sRGB-encoded). Ignored otherwise.
  render::ImageU8 labels;
  render::ImageF avatar;
};

// The side-by-side image of one frame: height panel_height, widths input_width and
// avatar_width (both even). INVALID_ARGUMENT for a wrong image type or empty images.
absl::StatusOr<cv::Mat> ComposePreviewFrame(const PreviewFrame& frame,
                                            const PreviewOptions& options, int input_width,
                                            int avatar_width);

class PreviewVideoWriter {
 public:
  // The file is created on the first Add (its size comes from the first frame).
  static absl::StatusOr<std::unique_ptr<PreviewVideoWriter>> Open(
      const std::string& path, const PreviewOptions& options = {});
  ~PreviewVideoWriter();

  // FAILED_PRECONDITION when OpenCV cannot open a writer for the path with either fourcc.
  absl::Status Add(const PreviewFrame& frame);
  // Finalises the file; frames() were written.
  absl::Status Close();
  int frames() const { return frames_; }
  const std::string& fourcc_used() const { return fourcc_used_; }  // empty before the first Add

 private:
  PreviewVideoWriter(std::string path, PreviewOptions options);
  std::string path_;
  PreviewOptions options_;
  cv::VideoWriter writer_;
  int input_width_ = 0, avatar_width_ = 0;
  int frames_ = 0;
  bool closed_ = false;
  std::string fourcc_used_;
};

}  // namespace avatar::motion

#endif  // AVATAR_COMMON_MOTION_PREVIEW_VIDEO_H_

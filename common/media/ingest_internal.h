// Pieces shared by ProbeVideo (video_ingest.cc) and ExtractFrames (frame_extract.cc):
// opening a capture without OpenCV's auto-rotation, timestamps, rotation, truncation rule.
// Internal to common/media.
#ifndef AVATAR_COMMON_MEDIA_INGEST_INTERNAL_H_
#define AVATAR_COMMON_MEDIA_INGEST_INTERNAL_H_

#include <cstdint>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/media/video_ingest.h"

namespace avatar::media::internal {

// Validates the file and its metadata (no decoding) and leaves `capture` open on it, with
// OpenCV's auto-rotation switched off (we rotate ourselves: see container_probe.h).
absl::StatusOr<VideoProbe> OpenAndCheck(const std::string& local_path,
                                        const IngestOptions& options, cv::VideoCapture* capture);

// Presentation time of each grabbed frame. OpenCV reports CAP_PROP_POS_MSEC from the frame's
// pts, but frames drained from the decoder at end of stream (B-frame reorder delay) come
// back with pts 0; a timestamp that does not advance is replaced by previous + 1/fps.
class FrameClock {
 public:
  explicit FrameClock(double fps) : period_s_(fps > 0 ? 1.0 / fps : 0.04) {}
  double Next(double pos_msec);
  double period_s() const { return period_s_; }

 private:
  double period_s_;
  double prev_s_ = -1;
};

// Turns a decoded (coded-orientation) frame upright: clockwise by rotation_cw_deg. If the
// frame already has the displayed size (some OpenCV build rotated it despite auto-rotation
// being off), it is returned unchanged, so a frame is never rotated twice.
absl::StatusOr<cv::Mat> Upright(const cv::Mat& decoded, const SourceFacts& facts);

// The truncation rule documented at ProbeVideo; `facts` must have decoded_* filled in.
// `verb` says how the frames were counted ("decoded" or "read"), for the message.
absl::Status CheckNotTruncated(const SourceFacts& facts, const IngestOptions& options,
                               const char* verb = "decoded");

// "3.1 GB"-style sizes for messages (decimal units, as file managers show them).
std::string HumanBytes(int64_t bytes);
// "2 GiB"-style limits.
std::string HumanLimit(int64_t bytes);

// Streams a local file through SHA-256.
absl::StatusOr<std::string> Sha256OfFile(const std::string& path);

}  // namespace avatar::media::internal

#endif  // AVATAR_COMMON_MEDIA_INGEST_INTERNAL_H_

// IngestOptions::Validate, ProbeVideo and the helpers it shares with frame_extract.cc.
#include "common/media/video_ingest.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <system_error>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/media/container_probe.h"
#include "common/media/ingest_internal.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"

namespace avatar::media {

absl::Status IngestOptions::Validate() const {
  auto bad = [](const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat("IngestOptions: ", what));
  };
  if (max_bytes <= 0) return bad("max_bytes must be > 0");
  if (!(min_duration_s > 0) || !(max_duration_s >= min_duration_s)) {
    return bad("need 0 < min_duration_s <= max_duration_s");
  }
  if (min_short_side_px < 1 || max_long_side_px < min_short_side_px) {
    return bad("need 1 <= min_short_side_px <= max_long_side_px");
  }
  if (!(min_fps > 0) || !(max_fps >= min_fps)) return bad("need 0 < min_fps <= max_fps");
  if (!(extract_fps >= 0) || !std::isfinite(extract_fps)) {
    return bad("extract_fps must be >= 0 (0 = every frame)");
  }
  if (max_frames < 1) return bad("max_frames must be >= 1");
  if (image_format != "jpg" && image_format != "png") {
    return bad(absl::StrCat("image_format must be \"jpg\" or \"png\", got \"", image_format,
                            "\""));
  }
  if (jpeg_quality < 1 || jpeg_quality > 100) return bad("jpeg_quality must be in 1..100");
  if (png_compression < 0 || png_compression > 9) return bad("png_compression must be in 0..9");
  if (max_output_long_side < 0) return bad("max_output_long_side must be >= 0 (0 = keep)");
  if (!(min_decoded_fraction > 0) || min_decoded_fraction > 1) {
    return bad("min_decoded_fraction must be in (0, 1]");
  }
  if (min_decoded_frames < 1) return bad("min_decoded_frames must be >= 1");
  if (max_bytes_to_hash < 0) return bad("max_bytes_to_hash must be >= 0");
  return absl::OkStatus();
}

namespace internal {
namespace {

std::string FourccString(double prop) {
  const auto code = static_cast<uint32_t>(static_cast<int64_t>(prop));
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((code >> (8 * i)) & 0xff);
    if (c >= 0x20 && c < 0x7f) s.push_back(c);
  }
  return s;
}

}  // namespace

std::string HumanBytes(int64_t bytes) {
  const double b = static_cast<double>(bytes);
  if (b >= 1e9) return absl::StrFormat("%.1f GB", b / 1e9);
  if (b >= 1e6) return absl::StrFormat("%.1f MB", b / 1e6);
  if (b >= 1e3) return absl::StrFormat("%.1f kB", b / 1e3);
  return absl::StrFormat("%d bytes", bytes);
}

// Limits are binary (2 GiB), sizes decimal as file managers show them: "3.1 GB; limit is 2 GiB".
std::string HumanLimit(int64_t bytes) {
  if (bytes % (int64_t{1} << 30) == 0) return absl::StrFormat("%d GiB", bytes >> 30);
  if (bytes % (int64_t{1} << 20) == 0) return absl::StrFormat("%d MiB", bytes >> 20);
  if (bytes % (int64_t{1} << 10) == 0) return absl::StrFormat("%d KiB", bytes >> 10);
  return absl::StrFormat("%d bytes", bytes);
}

absl::StatusOr<std::string> Sha256OfFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::UnavailableError(absl::StrCat("cannot read ", path));
  Sha256 hash;
  std::vector<char> buf(1 << 20);
  while (in) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    hash.Update(absl::string_view(buf.data(), static_cast<size_t>(in.gcount())));
  }
  if (in.bad()) return absl::UnavailableError(absl::StrCat("read error on ", path));
  return hash.HexDigest();
}

double FrameClock::Next(double pos_msec) {
  double t = pos_msec / 1000.0;
  if (prev_s_ < 0) {
    t = std::max(t, 0.0);
  } else if (!(t > prev_s_ + 1e-6)) {
    t = prev_s_ + period_s_;
  }
  prev_s_ = t;
  return t;
}

absl::StatusOr<cv::Mat> Upright(const cv::Mat& decoded, const SourceFacts& facts) {
  const bool quarter = facts.rotation_cw_deg == 90 || facts.rotation_cw_deg == 270;
  if (decoded.cols == facts.coded_width && decoded.rows == facts.coded_height) {
    if (facts.rotation_cw_deg == 0) return decoded;
    cv::Mat out;
    const int code = facts.rotation_cw_deg == 90    ? cv::ROTATE_90_CLOCKWISE
                     : facts.rotation_cw_deg == 180 ? cv::ROTATE_180
                                                    : cv::ROTATE_90_COUNTERCLOCKWISE;
    cv::rotate(decoded, out, code);
    return out;
  }
  if (quarter && decoded.cols == facts.coded_height && decoded.rows == facts.coded_width) {
    return decoded;  // already turned by the capture backend
  }
  return absl::DataLossError(absl::StrFormat(
      "decoded frame is %dx%d but the stream header says %dx%d", decoded.cols, decoded.rows,
      facts.coded_width, facts.coded_height));
}

absl::Status CheckNotTruncated(const SourceFacts& f, const IngestOptions& o, const char* verb) {
  if (f.decoded_frames < o.min_decoded_frames) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "truncated or corrupt: only %d frame(s) %s (need at least %d); re-export or "
        "re-upload the video", f.decoded_frames, verb, o.min_decoded_frames));
  }
  const bool frames_ok =
      f.frame_count <= 0 || f.decoded_frames >= o.min_decoded_fraction * f.frame_count;
  const bool span_ok =
      f.duration_s <= 0 || f.decoded_duration_s >= o.min_decoded_fraction * f.duration_s;
  if (frames_ok || span_ok) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrFormat(
      "truncated: %s %d of %d frames (%.2f s of %.2f s); the file is incomplete, "
      "re-upload it", verb, f.decoded_frames, f.frame_count, f.decoded_duration_s,
      f.duration_s));
}

absl::StatusOr<VideoProbe> OpenAndCheck(const std::string& path, const IngestOptions& o,
                                        cv::VideoCapture* cap) {
  RETURN_IF_ERROR(o.Validate());
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(st)) {
    return absl::NotFoundError(absl::StrCat("video file ", path, " does not exist"));
  }
  if (!std::filesystem::is_regular_file(st)) {
    return absl::InvalidArgumentError(absl::StrCat(path, " is not a regular file"));
  }
  const int64_t bytes = static_cast<int64_t>(std::filesystem::file_size(path, ec));
  if (ec) return absl::UnavailableError(absl::StrCat("cannot stat ", path, ": ", ec.message()));
  if (bytes == 0) {
    return absl::InvalidArgumentError(
        "file is empty (0 bytes): not a readable video container; the upload may have failed");
  }
  if (bytes > o.max_bytes) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "file is %s; limit is %s: trim or re-encode the video", HumanBytes(bytes),
        HumanLimit(o.max_bytes)));
  }
  ASSIGN_OR_RETURN(ContainerInfo container, ProbeContainer(path));
  if (container.video_streams == 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "no video stream: the %s file holds %d audio stream(s) and no video",
        container.format_name, container.audio_streams));
  }

  // libavformat happily "plays" a JPEG or PNG as a one-frame video via its image demuxers.
  if (container.format_name == "image2" || absl::EndsWith(container.format_name, "_pipe")) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "the file is a still image (%s), not a video; upload a video recording",
        container.format_name));
  }

  VideoProbe probe;
  probe.audio_streams = container.audio_streams;
  SourceFacts& f = probe.facts;
  f.source = path;
  f.bytes = bytes;
  f.container = container.format_name;
  f.rotation_cw_deg = container.rotation_cw_deg;
  try {
    if (!cap->open(path, cv::CAP_FFMPEG) || !cap->isOpened()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "video stream (%s) cannot be decoded by OpenCV's FFmpeg backend; re-encode to H.264",
          container.video_codec));
    }
    // Debian's OpenCV 4.6 rotates the wrong way (opencv/opencv#22088); rotate ourselves.
    cap->set(cv::CAP_PROP_ORIENTATION_AUTO, 0);
    f.coded_width = static_cast<int>(cap->get(cv::CAP_PROP_FRAME_WIDTH));
    f.coded_height = static_cast<int>(cap->get(cv::CAP_PROP_FRAME_HEIGHT));
    f.fps = cap->get(cv::CAP_PROP_FPS);
    f.frame_count = static_cast<int64_t>(std::llround(cap->get(cv::CAP_PROP_FRAME_COUNT)));
    f.codec = FourccString(cap->get(cv::CAP_PROP_FOURCC));
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("video stream cannot be opened by OpenCV: ", e.what()));
  }
  if (f.codec.empty()) f.codec = container.video_codec;
  if (!(f.fps > 0)) f.fps = container.fps;
  if (f.frame_count <= 0) f.frame_count = container.nb_frames;
  // If auto-rotation could not be switched off, OpenCV reports displayed sizes; undo that.
  const bool quarter = f.rotation_cw_deg == 90 || f.rotation_cw_deg == 270;
  if (quarter && f.coded_width == container.coded_height &&
      f.coded_height == container.coded_width && container.coded_width != container.coded_height) {
    std::swap(f.coded_width, f.coded_height);
  }
  f.width = quarter ? f.coded_height : f.coded_width;
  f.height = quarter ? f.coded_width : f.coded_height;
  f.duration_s = container.duration_s > 0 ? container.duration_s
                 : (f.fps > 0 && f.frame_count > 0) ? f.frame_count / f.fps
                                                    : 0;

  if (f.width <= 0 || f.height <= 0) {
    return absl::InvalidArgumentError("video stream has no picture size; the file is corrupt");
  }
  if (!(f.fps >= o.min_fps && f.fps <= o.max_fps)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "frame rate %.2f fps is outside the accepted %g..%g fps", f.fps, o.min_fps, o.max_fps));
  }
  const int short_side = std::min(f.width, f.height), long_side = std::max(f.width, f.height);
  if (short_side < o.min_short_side_px) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "resolution %dx%d below minimum %d px on the short side; record at a higher "
        "resolution", f.width, f.height, o.min_short_side_px));
  }
  if (long_side > o.max_long_side_px) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "resolution %dx%d above maximum %d px on the long side; downscale to 4K or less",
        f.width, f.height, o.max_long_side_px));
  }
  if (f.duration_s <= 0) {
    return absl::InvalidArgumentError("video duration is unknown; the file may be corrupt");
  }
  if (f.duration_s < o.min_duration_s) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "duration %.2f s is below the %g s minimum", f.duration_s, o.min_duration_s));
  }
  if (f.duration_s > o.max_duration_s) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "duration %.1f s is above the %g s maximum; trim the video", f.duration_s,
        o.max_duration_s));
  }
  if (bytes <= o.max_bytes_to_hash) {
    ASSIGN_OR_RETURN(f.sha256, Sha256OfFile(path));
  }
  return probe;
}

}  // namespace internal

absl::StatusOr<VideoProbe> ProbeVideo(const std::string& local_path,
                                      const IngestOptions& options) {
  cv::VideoCapture cap;
  ASSIGN_OR_RETURN(VideoProbe probe, internal::OpenAndCheck(local_path, options, &cap));
  using ProbePass = IngestOptions::ProbePass;
  if (options.probe_pass == ProbePass::kMetadata) return probe;
  SourceFacts& f = probe.facts;
  if (options.probe_pass == ProbePass::kPackets) {
    ASSIGN_OR_RETURN(PacketScan scan, ScanVideoPackets(local_path));
    f.decoded_frames = scan.packets;
    f.decoded_duration_s = scan.span_s;
    RETURN_IF_ERROR(internal::CheckNotTruncated(f, options, "read"));
    return probe;
  }
  internal::FrameClock clock(f.fps);
  double last_t = 0;
  try {
    while (cap.grab()) {
      last_t = clock.Next(cap.get(cv::CAP_PROP_POS_MSEC));
      ++f.decoded_frames;
    }
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "decoding failed after %d frames: %s", f.decoded_frames, e.what()));
  }
  f.decoded_duration_s = f.decoded_frames > 0 ? last_t + clock.period_s() : 0;
  RETURN_IF_ERROR(internal::CheckNotTruncated(f, options));
  return probe;
}

}  // namespace avatar::media

#include "common/media/container_probe.h"

#include <cmath>
#include <fstream>
#include <memory>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/display.h>
}

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace avatar::media {
namespace {

struct FormatContextCloser {
  void operator()(AVFormatContext* ctx) const { avformat_close_input(&ctx); }
};

std::string AvErrorString(int err) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(err, buf, sizeof(buf));
  return buf;
}

// An ISO-BMFF file (MP4/MOV) opens with an 'ftyp' box at byte 4. If libavformat still
// cannot open it, its 'moov' index is missing: an interrupted upload or unfinished recording.
bool LooksLikeIsoBmff(const std::string& path) {
  char head[8] = {0};
  std::ifstream in(path, std::ios::binary);
  in.read(head, sizeof(head));
  return in.gcount() == sizeof(head) && std::string(head + 4, 4) == "ftyp";
}

double Rational(AVRational r) { return r.den != 0 ? av_q2d(r) : 0.0; }

// av_display_rotation_get() returns the counter-clockwise angle the matrix rotates by;
// players turn the picture clockwise by that amount's negation. Snap to quarter turns.
int RotationCwDeg(const AVStream* st) {
  const uint8_t* sd = av_stream_get_side_data(st, AV_PKT_DATA_DISPLAYMATRIX, nullptr);
  if (sd == nullptr) return 0;
  const double ccw = av_display_rotation_get(reinterpret_cast<const int32_t*>(sd));
  if (std::isnan(ccw)) return 0;
  int cw = static_cast<int>(std::lround(-ccw / 90.0)) * 90;
  cw %= 360;
  if (cw < 0) cw += 360;
  return cw;
}

}  // namespace

absl::StatusOr<ContainerInfo> ProbeContainer(const std::string& local_path) {
  AVFormatContext* raw = nullptr;
  int err = avformat_open_input(&raw, local_path.c_str(), nullptr, nullptr);
  if (err < 0) {
    if (LooksLikeIsoBmff(local_path)) {
      return absl::InvalidArgumentError(
          "not a readable video container: MP4/MOV file without its index (moov box); the "
          "upload is incomplete or the recording was not finished, re-upload the whole file");
    }
    return absl::InvalidArgumentError(absl::StrCat(
        "not a readable video container (", AvErrorString(err), "); upload an MP4, MOV, "
        "MKV, WebM, AVI or MPEG file"));
  }
  std::unique_ptr<AVFormatContext, FormatContextCloser> ctx(raw);
  err = avformat_find_stream_info(ctx.get(), nullptr);
  if (err < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "not a readable video container: stream info unreadable (", AvErrorString(err), ")"));
  }
  ContainerInfo info;
  info.format_name = ctx->iformat != nullptr ? ctx->iformat->name : "";
  const AVStream* video = nullptr;
  for (unsigned i = 0; i < ctx->nb_streams; ++i) {
    const AVStream* st = ctx->streams[i];
    const AVMediaType type = st->codecpar->codec_type;
    if (type == AVMEDIA_TYPE_AUDIO) ++info.audio_streams;
    if (type == AVMEDIA_TYPE_VIDEO && !(st->disposition & AV_DISPOSITION_ATTACHED_PIC)) {
      if (video == nullptr) video = st;
      ++info.video_streams;
    }
  }
  if (video == nullptr) return info;
  info.video_codec = avcodec_get_name(video->codecpar->codec_id);
  info.coded_width = video->codecpar->width;
  info.coded_height = video->codecpar->height;
  info.fps = Rational(video->avg_frame_rate);
  if (info.fps <= 0) info.fps = Rational(video->r_frame_rate);
  info.nb_frames = video->nb_frames;
  if (video->duration != AV_NOPTS_VALUE && video->duration > 0) {
    info.duration_s = video->duration * Rational(video->time_base);
  } else if (ctx->duration != AV_NOPTS_VALUE && ctx->duration > 0) {
    info.duration_s = static_cast<double>(ctx->duration) / AV_TIME_BASE;
  }
  info.rotation_cw_deg = RotationCwDeg(video);
  return info;
}

}  // namespace avatar::media

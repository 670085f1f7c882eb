#include "common/media/container_probe.h"

#include <algorithm>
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

using FormatContextPtr = std::unique_ptr<AVFormatContext, FormatContextCloser>;

absl::StatusOr<FormatContextPtr> OpenContainer(const std::string& local_path) {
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
  FormatContextPtr ctx(raw);
  err = avformat_find_stream_info(ctx.get(), nullptr);
  if (err < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "not a readable video container: stream info unreadable (", AvErrorString(err), ")"));
  }
  return ctx;
}

bool IsVideo(const AVStream* st) {
  return st->codecpar->codec_type == AVMEDIA_TYPE_VIDEO &&
         !(st->disposition & AV_DISPOSITION_ATTACHED_PIC);
}

}  // namespace

absl::StatusOr<ContainerInfo> ProbeContainer(const std::string& local_path) {
  absl::StatusOr<FormatContextPtr> opened = OpenContainer(local_path);
  if (!opened.ok()) return opened.status();
  FormatContextPtr ctx = *std::move(opened);
  ContainerInfo info;
  info.format_name = ctx->iformat != nullptr ? ctx->iformat->name : "";
  const AVStream* video = nullptr;
  for (unsigned i = 0; i < ctx->nb_streams; ++i) {
    const AVStream* st = ctx->streams[i];
    const AVMediaType type = st->codecpar->codec_type;
    if (type == AVMEDIA_TYPE_AUDIO) ++info.audio_streams;
    if (IsVideo(st)) {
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

absl::StatusOr<PacketScan> ScanVideoPackets(const std::string& local_path) {
  absl::StatusOr<FormatContextPtr> opened = OpenContainer(local_path);
  if (!opened.ok()) return opened.status();
  FormatContextPtr ctx = *std::move(opened);
  int video = -1;
  for (unsigned i = 0; i < ctx->nb_streams; ++i) {
    if (video < 0 && IsVideo(ctx->streams[i])) {
      video = static_cast<int>(i);
    } else {
      ctx->streams[i]->discard = AVDISCARD_ALL;  // the demuxer skips their bytes
    }
  }
  PacketScan scan;
  if (video < 0) return scan;
  const AVRational tb = ctx->streams[video]->time_base;
  std::unique_ptr<AVPacket, void (*)(AVPacket*)> pkt(av_packet_alloc(),
                                                     [](AVPacket* p) { av_packet_free(&p); });
  if (pkt == nullptr) return absl::ResourceExhaustedError("av_packet_alloc failed");
  int64_t first = AV_NOPTS_VALUE, end = AV_NOPTS_VALUE;
  while (true) {
    const int err = av_read_frame(ctx.get(), pkt.get());
    if (err == AVERROR_EOF) break;
    if (err < 0) {
      scan.read_error = true;
      break;
    }
    if (pkt->stream_index == video) {
      if (pkt->flags & AV_PKT_FLAG_CORRUPT) {  // cut short by the end of the file
        av_packet_unref(pkt.get());
        scan.read_error = true;
        break;
      }
      ++scan.packets;
      const int64_t ts = pkt->pts != AV_NOPTS_VALUE ? pkt->pts : pkt->dts;
      if (ts != AV_NOPTS_VALUE) {
        if (first == AV_NOPTS_VALUE || ts < first) first = ts;
        const int64_t e = ts + std::max<int64_t>(pkt->duration, 0);
        if (end == AV_NOPTS_VALUE || e > end) end = e;
      }
    }
    av_packet_unref(pkt.get());
  }
  if (first != AV_NOPTS_VALUE && end != AV_NOPTS_VALUE) {
    scan.span_s = (end - first) * Rational(tb);
  }
  return scan;
}

}  // namespace avatar::media

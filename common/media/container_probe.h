// Container-level facts read with libavformat directly: which streams exist, the demuxer's
// name, the video stream's display matrix. OpenCV's VideoCapture cannot say *why* a file does
// not open (no container vs. audio only), and Debian's OpenCV 4.6 reports rotation with the
// wrong sign (opencv/opencv#22088), so ingest asks libavformat for these facts.
#ifndef AVATAR_COMMON_MEDIA_CONTAINER_PROBE_H_
#define AVATAR_COMMON_MEDIA_CONTAINER_PROBE_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"

namespace avatar::media {

struct ContainerInfo {
  std::string format_name;   // demuxer, e.g. "mov,mp4,m4a,3gp,3g2,mj2", "mpeg"
  int video_streams = 0;     // excluding attached pictures (cover art)
  int audio_streams = 0;
  // Facts about the first video stream (valid when video_streams > 0):
  std::string video_codec;   // libavcodec name, e.g. "h264", "mpeg1video"
  int coded_width = 0;
  int coded_height = 0;
  double fps = 0;            // avg_frame_rate, else r_frame_rate; 0 if unknown
  int64_t nb_frames = 0;     // from the index; 0 if the container does not say
  double duration_s = -1;    // stream duration, else container duration; -1 if unknown
  int rotation_cw_deg = 0;   // clockwise turn to display, from the display matrix: 0/90/180/270
};

// INVALID_ARGUMENT "not a readable video container" if libavformat cannot open or parse it.
// Does not decode any frame.
absl::StatusOr<ContainerInfo> ProbeContainer(const std::string& local_path);

// What a demux pass over the first video stream found: packets whose bytes are all in the
// file (a packet cut short by the end of the file, or any packet after a read error, does not
// count), and the presentation span they cover.
struct PacketScan {
  int64_t packets = 0;
  double span_s = 0;  // (largest pts + its duration) - (smallest pts), in seconds
  bool read_error = false;  // the pass stopped on an I/O or parse error, not at the end
};

// Reads every packet of the first video stream without decoding (other streams are skipped
// by the demuxer): the cheap way to tell a complete upload from a cut-off one, ~1 GB/s instead
// of a full decode. INVALID_ARGUMENT as ProbeContainer when the file does not open.
absl::StatusOr<PacketScan> ScanVideoPackets(const std::string& local_path);

}  // namespace avatar::media

#endif  // AVATAR_COMMON_MEDIA_CONTAINER_PROBE_H_

// FrameManifest: what the ingest stage extracted from one video (source facts plus one
// entry per stored frame image), its JSON form (<prefix>/manifest.json), and helpers for
// later stages (face analysis) to read the manifest and decode frames from the ObjectStore.
#ifndef AVATAR_COMMON_MEDIA_FRAME_MANIFEST_H_
#define AVATAR_COMMON_MEDIA_FRAME_MANIFEST_H_

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/objstore/object_store.h"

namespace avatar::media {

// Facts about the source video as ingest saw them. Sizes are as displayed (after rotation).
struct SourceFacts {
  std::string source;           // object key or local path the video came from
  int64_t bytes = 0;            // size of the source file
  std::string sha256;           // lowercase hex of the source bytes; empty if not computed
  std::string container;        // libavformat demuxer name, e.g. "mov,mp4,m4a,3gp,3g2,mj2"
  std::string codec;            // FourCC of the video stream, e.g. "avc1", "mpeg"
  int width = 0;                // displayed width in px (coded height if rotated 90/270)
  int height = 0;               // displayed height in px
  int coded_width = 0;          // width of the coded picture in px, before rotation
  int coded_height = 0;
  int rotation_cw_deg = 0;      // 0/90/180/270: clockwise turn applied to show the frame
  double fps = 0;               // nominal frame rate from the container
  int64_t frame_count = 0;      // frames the container claims (may be an estimate)
  double duration_s = 0;        // duration the container claims
  int64_t decoded_frames = 0;   // frames read: decoded, or demuxed by ProbeVideo (0: not scanned)
  double decoded_duration_s = 0;  // last decoded timestamp + one frame period
};

struct FrameEntry {
  int index = 0;                    // 0-based position in the manifest
  int64_t source_frame_number = 0;  // 0-based decode-order number in the source stream
  double timestamp_s = 0;           // presentation time from stream start
  int width = 0;                    // stored image size in px
  int height = 0;
  std::string key;                  // full ObjectStore key of the encoded image
  int64_t bytes = 0;                // size of the encoded image
};

struct FrameManifest {
  static constexpr int kVersion = 1;
  int version = kVersion;
  std::string prefix;               // output prefix the stage wrote under (no trailing '/')
  SourceFacts source;
  double requested_extract_fps = 0;  // IngestOptions::extract_fps (0 = every frame)
  double effective_extract_fps = 0;  // rate actually used (lowered to respect max_frames)
  std::string image_format;          // "jpg" or "png"
  std::vector<FrameEntry> frames;
};

// Key of the manifest under an output prefix: "<prefix>/manifest.json".
std::string ManifestKey(absl::string_view prefix);

std::string FrameManifestToJson(const FrameManifest& manifest);
// INVALID_ARGUMENT if `json` is not a well-formed manifest of a supported version.
absl::StatusOr<FrameManifest> FrameManifestFromJson(absl::string_view json);

// Reads and parses <prefix>/manifest.json. NOT_FOUND if absent; DATA_LOSS if unparsable.
absl::StatusOr<FrameManifest> ReadFrameManifest(ObjectStore* store, absl::string_view prefix);

// Fetches and decodes one frame as 8-bit BGR. DATA_LOSS if the bytes are not an image of
// the size the entry records.
absl::StatusOr<cv::Mat> LoadFrame(ObjectStore* store, const FrameEntry& entry);

}  // namespace avatar::media

#endif  // AVATAR_COMMON_MEDIA_FRAME_MANIFEST_H_

// The ingest stage's algorithm: validate an uploaded video (container, stream, size,
// duration, resolution, frame rate, truncation), then decode it, honour phone rotation
// metadata, sample frames at a fixed rate and store them as images plus a manifest.json in
// an ObjectStore. No RPC code: services/ingestion wraps these functions.
#ifndef AVATAR_COMMON_MEDIA_VIDEO_INGEST_H_
#define AVATAR_COMMON_MEDIA_VIDEO_INGEST_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/media/frame_manifest.h"
#include "common/objstore/object_store.h"
#include "common/util/cancel.h"

namespace avatar::media {

struct IngestOptions {
  // Largest accepted source file: 2 GiB.
  int64_t max_bytes = int64_t{2} << 30;
  // Accepted duration range: 0.5 s .. 20 min.
  double min_duration_s = 0.5;
  double max_duration_s = 20 * 60;
  // Displayed (post-rotation) resolution limits: the short side must be >= 64 px and the
  // long side <= 4096 px (4K DCI; larger is slow to decode and pointless for a face).
  int min_short_side_px = 64;
  int max_long_side_px = 4096;
  // Accepted nominal frame rate range.
  double min_fps = 5;
  double max_fps = 240;
  // Frames per second to extract, sampled by timestamp; 0 = every decoded frame.
  double extract_fps = 30;
  // Most frames stored; if duration * extract_fps would exceed it, the sampling rate is
  // lowered so the frames still span the whole video (manifest: effective_extract_fps).
  int max_frames = 3000;
  // Stored image format: "jpg" (with jpeg_quality) or "png" (with png_compression).
  std::string image_format = "jpg";
  int jpeg_quality = 95;   // 1..100
  int png_compression = 3;  // 0..9 (zlib level; 3 is a good speed/size trade-off)
  // Downscale stored frames so the long side is at most this many px; 0 = keep size.
  int max_output_long_side = 0;
  // Truncation rule (see ProbeVideo): the frames read (packets or decoded frames) must reach
  // this fraction of the claimed duration *or* of the claimed frame count, and at least
  // min_decoded_frames must be read.
  double min_decoded_fraction = 0.9;
  int min_decoded_frames = 2;
  // How ProbeVideo checks that the file is complete (the truncation rule below):
  //  kMetadata: container headers only (a cut-off file with its index in front passes);
  //  kPackets (default): read every video packet without decoding it (~1 GB/s: an upload's
  //    finish stays I/O-bound);
  //  kDecode: decode every frame (also catches a corrupt bitstream; a full decode pass costs
  //    ~20-50 MB/s of H.264 on one core).
  // ExtractFrames never needs this: it checks truncation on its own decode pass.
  enum class ProbePass { kMetadata, kPackets, kDecode };
  ProbePass probe_pass = ProbePass::kPackets;
  // SHA-256 of a local source is computed only up to this size (the read costs ~1 s/GB);
  // ExtractFramesFromObject always records the store's own checksum.
  int64_t max_bytes_to_hash = int64_t{256} << 20;

  absl::Status Validate() const;
};

// Facts about a video, after validation. Sizes are as displayed (after rotation).
struct VideoProbe {
  SourceFacts facts;       // decoded_frames / decoded_duration_s set when a pass ran
  int audio_streams = 0;
};

// Opens `local_path` with OpenCV's FFmpeg backend and checks it against `options`.
// Every rejection is INVALID_ARGUMENT with a reason a user can act on (NOT_FOUND if the path
// does not exist). Truncation rule, unless options.probe_pass is kMetadata: read every frame
// (as packets, or decoded with kDecode); the file is truncated if fewer than
// min_decoded_frames are read, or if the span read (last timestamp + one frame) is below
// min_decoded_fraction of the claimed duration AND fewer than min_decoded_fraction of the
// claimed frames were read. Requiring both to fall short
// tolerates one wrong metadata field (e.g. frame counts that MPEG-PS only estimates).
absl::StatusOr<VideoProbe> ProbeVideo(const std::string& local_path,
                                      const IngestOptions& options);

// Validates (ProbeVideo without the separate decode pass), then decodes `local_path`, turns
// frames upright per the rotation metadata, keeps one frame per 1/effective_extract_fps
// seconds of presentation time and Puts each as "<output_prefix>/frames/<000000>.<ext>", then
// writes "<output_prefix>/manifest.json" last. output_prefix must hold no objects yet
// (FAILED_PRECONDITION otherwise). Cancellation is checked per decoded frame. On any error
// (including CANCELLED) every object this call wrote is deleted before returning.
absl::StatusOr<FrameManifest> ExtractFrames(const std::string& local_path, ObjectStore* store,
                                            const std::string& output_prefix,
                                            const IngestOptions& options,
                                            const CancelToken* cancel,
                                            const ProgressFn& progress);

// Same, for a video stored in `store` under `source_key`: checks its size first, streams it
// to a temporary file in `scratch_dir` (removed afterwards, also on error), and extracts.
// Progress: the download is the first 10 %, extraction the rest.
absl::StatusOr<FrameManifest> ExtractFramesFromObject(ObjectStore* store,
                                                      const std::string& source_key,
                                                      const std::string& scratch_dir,
                                                      const std::string& output_prefix,
                                                      const IngestOptions& options,
                                                      const CancelToken* cancel,
                                                      const ProgressFn& progress);

}  // namespace avatar::media

#endif  // AVATAR_COMMON_MEDIA_VIDEO_INGEST_H_

// ExtractFrames / ExtractFramesFromObject: decode, sample by timestamp, encode, store, and
// clean up everything written if anything fails.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <system_error>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/media/ingest_internal.h"
#include "common/media/video_ingest.h"
#include "common/util/ids.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"

namespace avatar::media {
namespace {

// Deletes every key this run wrote unless dismissed: failures leave nothing behind.
class WrittenObjects {
 public:
  explicit WrittenObjects(ObjectStore* store) : store_(store) {}
  ~WrittenObjects() {
    if (dismissed_) return;
    for (const std::string& key : keys_) store_->Delete(key).IgnoreError();
  }
  void Add(std::string key) { keys_.push_back(std::move(key)); }
  void Dismiss() { dismissed_ = true; }

 private:
  ObjectStore* store_;
  std::vector<std::string> keys_;
  bool dismissed_ = false;
};

// Decides, frame by frame, whether a presentation time starts a new sampling slot of
// 1/rate s. A quarter source period of slack keeps jittery timestamps from skipping slots.
class Sampler {
 public:
  Sampler(double rate, double source_period_s)
      : rate_(rate), slack_s_(0.25 * source_period_s) {}
  bool Take(double t) {
    if (rate_ <= 0) return true;  // every frame
    if (t + slack_s_ < next_s_) return false;
    next_s_ = (std::floor((t + slack_s_) * rate_) + 1) / rate_;
    return true;
  }

 private:
  double rate_;
  double slack_s_;
  double next_s_ = 0;
};

absl::Status ProgressCancelled(const CancelToken* cancel) {
  return cancel != nullptr ? cancel->Check() : absl::OkStatus();
}

std::string NormalizePrefix(std::string prefix) {
  while (!prefix.empty() && prefix.back() == '/') prefix.pop_back();
  return prefix;
}

// overrides: facts that the caller knows better (object key and checksum).
absl::StatusOr<FrameManifest> ExtractImpl(const std::string& local_path, ObjectStore* store,
                                          const std::string& raw_prefix,
                                          const IngestOptions& options,
                                          const CancelToken* cancel,
                                          const ProgressFn& progress,
                                          const SourceFacts* overrides) {
  if (store == nullptr) return absl::InvalidArgumentError("ExtractFrames: store is null");
  const std::string prefix = NormalizePrefix(raw_prefix);
  if (prefix.empty()) return absl::InvalidArgumentError("ExtractFrames: output_prefix is empty");
  RETURN_IF_ERROR(ValidateKey(ManifestKey(prefix)));
  {
    ASSIGN_OR_RETURN(ListResult existing, store->List(prefix + "/", 1));
    if (!existing.objects.empty()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "output prefix '", prefix, "/' already holds objects (e.g. '",
          existing.objects[0].key, "'); delete them or choose a new prefix"));
    }
  }

  IngestOptions open_options = options;
  if (overrides != nullptr) open_options.max_bytes_to_hash = 0;  // checksum already known
  cv::VideoCapture cap;
  ASSIGN_OR_RETURN(VideoProbe probe, internal::OpenAndCheck(local_path, open_options, &cap));
  SourceFacts& src = probe.facts;
  if (overrides != nullptr) {
    src.source = overrides->source;
    src.sha256 = overrides->sha256;
  }

  // Sampling rate: every frame when asked (or when asking more than the source has), lowered
  // so that at most max_frames are spread across the whole duration.
  double rate = options.extract_fps;
  if (rate <= 0 || rate >= src.fps) rate = 0;
  const double budget_rate = options.max_frames / src.duration_s;
  const double planned_rate = rate > 0 ? rate : src.fps;
  if (planned_rate > budget_rate) rate = budget_rate;

  FrameManifest manifest;
  manifest.prefix = prefix;
  manifest.requested_extract_fps = options.extract_fps;
  manifest.effective_extract_fps = rate > 0 ? rate : src.fps;
  manifest.image_format = options.image_format;

  std::vector<int> encode_params;
  if (options.image_format == "jpg") {
    encode_params = {cv::IMWRITE_JPEG_QUALITY, options.jpeg_quality};
  } else {
    encode_params = {cv::IMWRITE_PNG_COMPRESSION, options.png_compression};
  }
  const std::string ext = "." + options.image_format;

  WrittenObjects written(store);
  internal::FrameClock clock(src.fps);
  Sampler sampler(rate, clock.period_s());
  const int64_t expected = std::max<int64_t>(src.frame_count, 1);
  WriteOptions create_only;
  create_only.if_generation_match = 0;
  double last_t = 0;
  cv::Mat decoded;
  std::vector<uchar> encoded;
  try {
    while (static_cast<int>(manifest.frames.size()) < options.max_frames) {
      RETURN_IF_ERROR(ProgressCancelled(cancel));
      if (!cap.grab()) break;
      const int64_t frame_number = src.decoded_frames++;
      last_t = clock.Next(cap.get(cv::CAP_PROP_POS_MSEC));
      if (!sampler.Take(last_t)) continue;
      if (!cap.retrieve(decoded) || decoded.empty()) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "frame %d decoded but could not be converted to an image", frame_number));
      }
      ASSIGN_OR_RETURN(cv::Mat image, internal::Upright(decoded, src));
      const int long_side = std::max(image.cols, image.rows);
      if (options.max_output_long_side > 0 && long_side > options.max_output_long_side) {
        const double s = static_cast<double>(options.max_output_long_side) / long_side;
        cv::Mat small;
        cv::resize(image, small,
                   cv::Size(std::max(1, static_cast<int>(std::lround(image.cols * s))),
                            std::max(1, static_cast<int>(std::lround(image.rows * s)))),
                   0, 0, cv::INTER_AREA);
        image = small;
      }
      if (!cv::imencode(ext, image, encoded, encode_params)) {
        return absl::InternalError(absl::StrCat("cv::imencode(", ext, ") failed"));
      }
      FrameEntry entry;
      entry.index = static_cast<int>(manifest.frames.size());
      entry.source_frame_number = frame_number;
      entry.timestamp_s = last_t;
      entry.width = image.cols;
      entry.height = image.rows;
      entry.key = absl::StrFormat("%s/frames/%06d%s", prefix, entry.index, ext);
      entry.bytes = static_cast<int64_t>(encoded.size());
      absl::StatusOr<ObjectInfo> put = store->Put(
          entry.key,
          absl::string_view(reinterpret_cast<const char*>(encoded.data()), encoded.size()),
          create_only);
      if (!put.ok()) return Annotate(put.status(), absl::StrCat("storing frame ", entry.key));
      written.Add(entry.key);
      manifest.frames.push_back(std::move(entry));
      if (progress) {
        progress(std::min(0.99, static_cast<double>(src.decoded_frames) / expected),
                 absl::StrFormat("decoded %d of ~%d frames, stored %d", src.decoded_frames,
                                 expected, manifest.frames.size()));
      }
    }
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "decoding failed after %d frames: %s", src.decoded_frames, e.what()));
  }
  src.decoded_duration_s = src.decoded_frames > 0 ? last_t + clock.period_s() : 0;
  // Stopping at max_frames ends decoding early on purpose; only a full pass can be judged.
  if (static_cast<int>(manifest.frames.size()) < options.max_frames) {
    RETURN_IF_ERROR(internal::CheckNotTruncated(src, options));
  }
  if (manifest.frames.empty()) {
    return absl::InvalidArgumentError("no frame could be extracted from the video");
  }
  manifest.source = src;
  const std::string manifest_key = ManifestKey(prefix);
  absl::StatusOr<ObjectInfo> put =
      store->Put(manifest_key, FrameManifestToJson(manifest), create_only);
  if (!put.ok()) return Annotate(put.status(), absl::StrCat("storing ", manifest_key));
  written.Add(manifest_key);
  // A cancel that raced the last frame still wins: the caller asked for nothing to remain.
  RETURN_IF_ERROR(ProgressCancelled(cancel));
  written.Dismiss();
  if (progress) progress(1.0, absl::StrFormat("stored %d frames", manifest.frames.size()));
  return manifest;
}

// Removes a file when it goes out of scope.
struct TempFile {
  std::string path;
  ~TempFile() {
    std::error_code ec;
    if (!path.empty()) std::filesystem::remove(path, ec);
  }
};

}  // namespace

absl::StatusOr<FrameManifest> ExtractFrames(const std::string& local_path, ObjectStore* store,
                                            const std::string& output_prefix,
                                            const IngestOptions& options,
                                            const CancelToken* cancel,
                                            const ProgressFn& progress) {
  return ExtractImpl(local_path, store, output_prefix, options, cancel, progress, nullptr);
}

absl::StatusOr<FrameManifest> ExtractFramesFromObject(ObjectStore* store,
                                                      const std::string& source_key,
                                                      const std::string& scratch_dir,
                                                      const std::string& output_prefix,
                                                      const IngestOptions& options,
                                                      const CancelToken* cancel,
                                                      const ProgressFn& progress) {
  if (store == nullptr) return absl::InvalidArgumentError("ExtractFramesFromObject: null store");
  RETURN_IF_ERROR(options.Validate());
  absl::StatusOr<std::unique_ptr<ObjectReader>> reader_or = store->NewReader(source_key);
  if (!reader_or.ok()) {
    return Annotate(reader_or.status(), absl::StrCat("opening uploaded video ", source_key));
  }
  std::unique_ptr<ObjectReader> reader = std::move(reader_or).value();
  const ObjectInfo info = reader->info();
  // Reject before downloading: a 3 GB object should not fill the scratch disk first.
  if (info.size == 0) {
    return absl::InvalidArgumentError(
        "file is empty (0 bytes): not a readable video container; the upload may have failed");
  }
  if (info.size > options.max_bytes) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "file is %s; limit is %s: trim or re-encode the video",
        internal::HumanBytes(info.size), internal::HumanLimit(options.max_bytes)));
  }
  std::error_code ec;
  std::filesystem::create_directories(scratch_dir, ec);
  if (ec) {
    return absl::UnavailableError(
        absl::StrCat("cannot create scratch dir ", scratch_dir, ": ", ec.message()));
  }
  // Keep a plausible extension: libavformat's probing uses it as a tie-breaker.
  std::string ext = std::filesystem::path(source_key).extension().string();
  if (ext.size() > 6 || ext.find_first_not_of(".abcdefghijklmnopqrstuvwxyz0123456789") !=
                            std::string::npos) {
    ext = ".bin";
  }
  TempFile tmp;
  tmp.path = (std::filesystem::path(scratch_dir) / (NewId("ingest") + ext)).string();
  {
    std::ofstream out(tmp.path, std::ios::binary | std::ios::trunc);
    if (!out) return absl::UnavailableError(absl::StrCat("cannot write ", tmp.path));
    std::string chunk;
    int64_t copied = 0;
    while (true) {
      RETURN_IF_ERROR(ProgressCancelled(cancel));
      RETURN_IF_ERROR(reader->Read(4 << 20, &chunk));
      if (chunk.empty()) break;
      out.write(chunk.data(), static_cast<std::streamsize>(chunk.size()));
      if (!out) return absl::UnavailableError(absl::StrCat("write failed on ", tmp.path));
      copied += static_cast<int64_t>(chunk.size());
      if (progress) {
        progress(0.1 * copied / info.size,
                 absl::StrFormat("downloaded %s of %s", internal::HumanBytes(copied),
                                 internal::HumanBytes(info.size)));
      }
    }
    out.close();
    if (!out) return absl::UnavailableError(absl::StrCat("write failed on ", tmp.path));
  }
  reader.reset();  // do not pin the source generation while extracting
  SourceFacts overrides;
  overrides.source = source_key;
  overrides.sha256 = info.sha256;
  ProgressFn scaled;
  if (progress) {
    scaled = [&progress](double fraction, const std::string& message) {
      progress(0.1 + 0.9 * fraction, message);
    };
  }
  return ExtractImpl(tmp.path, store, output_prefix, options, cancel, scaled, &overrides);
}

}  // namespace avatar::media

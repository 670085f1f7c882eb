#include "common/media/frame_manifest.h"

#include <exception>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/util/status_macros.h"

namespace avatar::media {

using nlohmann::json;

void to_json(json& j, const SourceFacts& s) {
  j = json{{"source", s.source},
           {"bytes", s.bytes},
           {"sha256", s.sha256},
           {"container", s.container},
           {"codec", s.codec},
           {"width", s.width},
           {"height", s.height},
           {"coded_width", s.coded_width},
           {"coded_height", s.coded_height},
           {"rotation_cw_deg", s.rotation_cw_deg},
           {"fps", s.fps},
           {"frame_count", s.frame_count},
           {"duration_s", s.duration_s},
           {"decoded_frames", s.decoded_frames},
           {"decoded_duration_s", s.decoded_duration_s}};
}

void from_json(const json& j, SourceFacts& s) {
  j.at("source").get_to(s.source);
  j.at("bytes").get_to(s.bytes);
  j.at("sha256").get_to(s.sha256);
  j.at("container").get_to(s.container);
  j.at("codec").get_to(s.codec);
  j.at("width").get_to(s.width);
  j.at("height").get_to(s.height);
  j.at("coded_width").get_to(s.coded_width);
  j.at("coded_height").get_to(s.coded_height);
  j.at("rotation_cw_deg").get_to(s.rotation_cw_deg);
  j.at("fps").get_to(s.fps);
  j.at("frame_count").get_to(s.frame_count);
  j.at("duration_s").get_to(s.duration_s);
  j.at("decoded_frames").get_to(s.decoded_frames);
  j.at("decoded_duration_s").get_to(s.decoded_duration_s);
}

void to_json(json& j, const FrameEntry& f) {
  j = json{{"index", f.index},   {"source_frame_number", f.source_frame_number},
           {"timestamp_s", f.timestamp_s}, {"width", f.width},
           {"height", f.height}, {"key", f.key},
           {"bytes", f.bytes}};
}

void from_json(const json& j, FrameEntry& f) {
  j.at("index").get_to(f.index);
  j.at("source_frame_number").get_to(f.source_frame_number);
  j.at("timestamp_s").get_to(f.timestamp_s);
  j.at("width").get_to(f.width);
  j.at("height").get_to(f.height);
  j.at("key").get_to(f.key);
  j.at("bytes").get_to(f.bytes);
}

std::string ManifestKey(absl::string_view prefix) {
  return absl::StrCat(prefix, "/manifest.json");
}

std::string FrameManifestToJson(const FrameManifest& m) {
  json j{{"version", m.version},
         {"prefix", m.prefix},
         {"source", m.source},
         {"requested_extract_fps", m.requested_extract_fps},
         {"effective_extract_fps", m.effective_extract_fps},
         {"image_format", m.image_format},
         {"frames", m.frames}};
  return j.dump(1);
}

absl::StatusOr<FrameManifest> FrameManifestFromJson(absl::string_view text) {
  FrameManifest m;
  try {
    json j = json::parse(text.begin(), text.end());
    j.at("version").get_to(m.version);
    if (m.version != FrameManifest::kVersion) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "frame manifest version %d is not supported (expected %d)", m.version,
          FrameManifest::kVersion));
    }
    j.at("prefix").get_to(m.prefix);
    j.at("source").get_to(m.source);
    j.at("requested_extract_fps").get_to(m.requested_extract_fps);
    j.at("effective_extract_fps").get_to(m.effective_extract_fps);
    j.at("image_format").get_to(m.image_format);
    j.at("frames").get_to(m.frames);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("malformed frame manifest: ", e.what()));
  }
  for (size_t i = 0; i < m.frames.size(); ++i) {
    if (m.frames[i].index != static_cast<int>(i)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "malformed frame manifest: entry %d has index %d", i, m.frames[i].index));
    }
  }
  return m;
}

absl::StatusOr<FrameManifest> ReadFrameManifest(ObjectStore* store, absl::string_view prefix) {
  const std::string key = ManifestKey(prefix);
  absl::StatusOr<std::string> text = store->Get(key);
  if (!text.ok()) return Annotate(text.status(), absl::StrCat("reading frame manifest ", key));
  absl::StatusOr<FrameManifest> m = FrameManifestFromJson(*text);
  if (!m.ok()) return absl::DataLossError(absl::StrCat(key, ": ", m.status().message()));
  return m;
}

absl::StatusOr<cv::Mat> LoadFrame(ObjectStore* store, const FrameEntry& entry) {
  ASSIGN_OR_RETURN(std::string bytes, store->Get(entry.key));
  cv::Mat image;
  try {
    const std::vector<uchar> buf(bytes.begin(), bytes.end());
    image = cv::imdecode(buf, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    return absl::DataLossError(absl::StrCat("frame ", entry.key, " does not decode: ", e.what()));
  }
  if (image.empty()) {
    return absl::DataLossError(absl::StrCat("frame ", entry.key, " is not a decodable image"));
  }
  if (image.cols != entry.width || image.rows != entry.height) {
    return absl::DataLossError(absl::StrFormat("frame %s is %dx%d, manifest says %dx%d",
                                               entry.key, image.cols, image.rows, entry.width,
                                               entry.height));
  }
  return image;
}

}  // namespace avatar::media

// Tests of the ingest stage on real files: GRID clips and the fixtures made by
// tests/data/make_media_fixtures.sh (rotated phone-style clips, truncated/corrupt files).
#include "common/media/video_ingest.h"

#include <atomic>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_format.h"
#include "common/media/container_probe.h"
#include "common/media/frame_manifest.h"
#include "common/objstore/fs_object_store.h"
#include "common/objstore/memory_object_store.h"
#include "common/util/cancel.h"
#include "common/util/ids.h"
#include "common/util/sha256.h"

namespace avatar::media {
namespace {

using ::testing::HasSubstr;

// GRID clips are 3.0 s at 25 fps; at 10 fps sampling that is 30 frames, +-1 at the edges.
constexpr int kGridFrames = 75;
constexpr int kGridFramesAt10Fps = 30;
constexpr int kFrameCountSlack = 1;
// Sampled timestamps sit at or just after each 0.1 s slot start: within one source period.
constexpr double kGridPeriodS = 1.0 / 25;
// Mean absolute difference (8-bit levels, all channels) between our upright frame and
// ffmpeg's own autorotated frame: both decode the same H.264 picture, the reference went
// through a q2 JPEG and ours through a q95 one, so they differ by compression noise only
// (measured ~1.5). Turned the wrong way round the same frame differs by ~67.
constexpr double kMaxRotatedMeanAbsDiff = 3.0;
constexpr double kMinWrongRotationMeanAbsDiff = 20.0;

std::string Data(const std::string& rel) {
  return std::string(AVATAR_SOURCE_DIR) + "/tests/data/" + rel;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::vector<std::string> AllKeys(ObjectStore* store) {
  std::vector<std::string> keys;
  std::string token;
  do {
    absl::StatusOr<ListResult> page = store->List("", 1000, token);
    EXPECT_TRUE(page.ok()) << page.status();
    if (!page.ok()) break;
    for (const ObjectInfo& o : page->objects) keys.push_back(o.key);
    token = page->next_page_token;
  } while (!token.empty());
  return keys;
}

double MeanAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  return cv::norm(a, b, cv::NORM_L1) / (static_cast<double>(a.total()) * a.channels());
}

class TempDir {
 public:
  TempDir() : path_(std::filesystem::temp_directory_path() / NewId("media_test")) {
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string path() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

TEST(IngestOptionsTest, DefaultsValidAndBadValuesRejected) {
  EXPECT_TRUE(IngestOptions().Validate().ok());
  IngestOptions o;
  o.image_format = "gif";
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(o.Validate().message(), HasSubstr("image_format must be \"jpg\" or \"png\""));
  o = IngestOptions();
  o.extract_fps = -1;
  EXPECT_THAT(o.Validate().message(), HasSubstr("extract_fps must be >= 0"));
  o = IngestOptions();
  o.min_duration_s = 10;
  o.max_duration_s = 5;
  EXPECT_THAT(o.Validate().message(), HasSubstr("min_duration_s <= max_duration_s"));
}

TEST(ProbeVideoTest, GridClipFacts) {
  absl::StatusOr<VideoProbe> p = ProbeVideo(Data("grid/bbaf2n.mpg"), IngestOptions());
  ASSERT_TRUE(p.ok()) << p.status();
  const SourceFacts& f = p->facts;
  EXPECT_EQ(f.width, 360);
  EXPECT_EQ(f.height, 288);
  EXPECT_EQ(f.rotation_cw_deg, 0);
  EXPECT_NEAR(f.fps, 25.0, 1e-6);
  EXPECT_EQ(f.frame_count, kGridFrames);
  EXPECT_NEAR(f.duration_s, 3.0, 0.05);
  EXPECT_EQ(f.decoded_frames, kGridFrames);
  EXPECT_NEAR(f.decoded_duration_s, 3.0, 0.05);
  EXPECT_EQ(f.container, "mpeg");
  EXPECT_FALSE(f.codec.empty());
  EXPECT_EQ(f.sha256, Sha256Hex(ReadFile(Data("grid/bbaf2n.mpg"))));
  EXPECT_EQ(p->audio_streams, 1);
}

TEST(ProbeVideoTest, H264Mp4Facts) {
  absl::StatusOr<VideoProbe> p = ProbeVideo(Data("media/grid_h264.mp4"), IngestOptions());
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->facts.codec, "avc1");
  EXPECT_EQ(p->facts.frame_count, kGridFrames);
  EXPECT_EQ(p->facts.decoded_frames, kGridFrames);
  EXPECT_THAT(p->facts.container, HasSubstr("mp4"));
}

TEST(ProbeVideoTest, PhoneRotationMetadataSwapsDisplayedSize) {
  for (int rot : {90, 270}) {
    absl::StatusOr<VideoProbe> p =
        ProbeVideo(Data("media/portrait_rot" + std::to_string(rot) + ".mp4"), IngestOptions());
    ASSERT_TRUE(p.ok()) << p.status();
    EXPECT_EQ(p->facts.rotation_cw_deg, rot);
    EXPECT_EQ(p->facts.coded_width, 360);
    EXPECT_EQ(p->facts.coded_height, 288);
    EXPECT_EQ(p->facts.width, 288);
    EXPECT_EQ(p->facts.height, 360);
  }
}

struct BadCase {
  std::string file;
  absl::StatusCode code;
  std::string message;
};

std::vector<BadCase> BadCases() {
  using C = absl::StatusCode;
  return {
      {"media/empty.mp4", C::kInvalidArgument, "file is empty (0 bytes)"},
      {"media/random.bin", C::kInvalidArgument, "not a readable video container"},
      {"media/audio_only.m4a", C::kInvalidArgument, "no video stream"},
      {"media/tiny_32x24.mp4", C::kInvalidArgument, "resolution 32x24 below minimum 64 px"},
      {"media/short_0p2s.mp4", C::kInvalidArgument, "duration 0.20 s is below the 0.5 s minimum"},
      // "read 14" by ProbeVideo's packet pass, "decoded 12" by ExtractFrames (decoder delay).
      {"media/truncated.mp4", C::kInvalidArgument, "of 75 frames"},
      {"media/truncated_nomoov.mp4", C::kInvalidArgument,
       "MP4/MOV file without its index (moov box)"},
      {"media/portrait_rot90_ref0.jpg", C::kInvalidArgument, "the file is a still image (image2), not a video"},
      {"media/does_not_exist.mp4", C::kNotFound, "does not exist"},
  };
}

TEST(ProbeVideoTest, BadFilesRejectedWithReason) {
  for (const BadCase& c : BadCases()) {
    SCOPED_TRACE(c.file);
    absl::StatusOr<VideoProbe> p = ProbeVideo(Data(c.file), IngestOptions());
    ASSERT_FALSE(p.ok());
    EXPECT_EQ(p.status().code(), c.code) << p.status();
    EXPECT_THAT(p.status().message(), HasSubstr(c.message));
  }
}

TEST(ProbeVideoTest, MetadataOnlyProbeSkipsTheFramePass) {
  IngestOptions o;
  o.probe_pass = IngestOptions::ProbePass::kMetadata;
  // Truncation needs a pass over the frames, so the metadata-only probe accepts the file.
  absl::StatusOr<VideoProbe> p = ProbeVideo(Data("media/truncated.mp4"), o);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->facts.frame_count, kGridFrames);
  EXPECT_EQ(p->facts.decoded_frames, 0);
}

// The packet pass (default) and the decode pass count the same frames over the same span on
// complete files of every container the fixtures hold, and both reject the cut-off one.
TEST(ProbeVideoTest, PacketPassAgreesWithDecodePass) {
  IngestOptions decode;
  decode.probe_pass = IngestOptions::ProbePass::kDecode;
  for (const char* file : {"grid/bbaf2n.mpg", "media/grid_h264.mp4", "media/portrait_rot90.mp4",
                           "media/portrait_rot270.mp4"}) {
    SCOPED_TRACE(file);
    absl::StatusOr<VideoProbe> by_packets = ProbeVideo(Data(file), IngestOptions());
    absl::StatusOr<VideoProbe> by_decode = ProbeVideo(Data(file), decode);
    ASSERT_TRUE(by_packets.ok()) << by_packets.status();
    ASSERT_TRUE(by_decode.ok()) << by_decode.status();
    EXPECT_GT(by_packets->facts.decoded_frames, 0);
    EXPECT_EQ(by_packets->facts.decoded_frames, by_decode->facts.decoded_frames);
    EXPECT_NEAR(by_packets->facts.decoded_duration_s, by_decode->facts.decoded_duration_s,
                1.5 / by_decode->facts.fps);
  }
  absl::StatusOr<VideoProbe> cut = ProbeVideo(Data("media/truncated.mp4"), IngestOptions());
  ASSERT_FALSE(cut.ok());
  EXPECT_THAT(cut.status().message(), HasSubstr("truncated: read 14 of 75 frames"));
  cut = ProbeVideo(Data("media/truncated.mp4"), decode);
  ASSERT_FALSE(cut.ok());
  EXPECT_THAT(cut.status().message(), HasSubstr("truncated: decoded 12 of 75 frames"));
  absl::StatusOr<PacketScan> scan = ScanVideoPackets(Data("media/truncated.mp4"));
  ASSERT_TRUE(scan.ok()) << scan.status();
  EXPECT_TRUE(scan->read_error);  // the last sample runs past the end of the file
  scan = ScanVideoPackets(Data("media/audio_only.m4a"));
  ASSERT_TRUE(scan.ok()) << scan.status();
  EXPECT_EQ(scan->packets, 0);
  EXPECT_EQ(ScanVideoPackets(Data("media/random.bin")).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ProbeVideoTest, LimitsFromOptions) {
  const std::string grid = Data("grid/bbaf2n.mpg");
  struct Limit {
    IngestOptions options;
    std::string message;
  };
  std::vector<Limit> limits(5);
  limits[0].options.max_bytes = 256 << 10;
  limits[0].message = "file is 452.6 kB; limit is 256 KiB";
  limits[1].options.min_fps = 30;
  limits[1].message = "frame rate 25.00 fps is outside the accepted 30..240 fps";
  limits[2].options.max_duration_s = 2;
  limits[2].message = "duration 3.0 s is above the 2 s maximum";
  limits[3].options.max_long_side_px = 300;
  limits[3].message = "resolution 360x288 above maximum 300 px on the long side";
  limits[4].options.min_short_side_px = 300;
  limits[4].message = "resolution 360x288 below minimum 300 px";
  for (const Limit& l : limits) {
    absl::StatusOr<VideoProbe> p = ProbeVideo(grid, l.options);
    ASSERT_FALSE(p.ok()) << l.message;
    EXPECT_EQ(p.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(p.status().message(), HasSubstr(l.message));
  }
}

TEST(ExtractFramesTest, BadFilesLeaveNothingBehind) {
  for (const BadCase& c : BadCases()) {
    SCOPED_TRACE(c.file);
    std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
    absl::StatusOr<FrameManifest> m =
        ExtractFrames(Data(c.file), store.get(), "videos/v1", IngestOptions(), nullptr, {});
    ASSERT_FALSE(m.ok());
    EXPECT_EQ(m.status().code(), c.code) << m.status();
    EXPECT_THAT(m.status().message(), HasSubstr(c.message));
    EXPECT_THAT(AllKeys(store.get()), ::testing::IsEmpty());
  }
}

TEST(ExtractFramesTest, GridClipAt10FpsWithManifestRoundtrip) {
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  std::vector<double> fractions;
  ProgressFn progress = [&](double f, const std::string&) { fractions.push_back(f); };
  IngestOptions opts;
  opts.extract_fps = 10;  // below the clip's 25 fps: sampled by timestamp
  absl::StatusOr<FrameManifest> m = ExtractFrames(Data("grid/bbaf2n.mpg"), store.get(),
                                                  "videos/v1/", opts, nullptr, progress);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->prefix, "videos/v1");
  EXPECT_NEAR(static_cast<int>(m->frames.size()), kGridFramesAt10Fps, kFrameCountSlack);
  EXPECT_EQ(m->source.decoded_frames, kGridFrames);
  EXPECT_DOUBLE_EQ(m->effective_extract_fps, 10.0);
  for (size_t i = 0; i < m->frames.size(); ++i) {
    const FrameEntry& e = m->frames[i];
    EXPECT_EQ(e.index, static_cast<int>(i));
    EXPECT_EQ(e.key, absl::StrFormat("videos/v1/frames/%06d.jpg", i));
    EXPECT_EQ(e.width, 360);
    EXPECT_EQ(e.height, 288);
    EXPECT_GT(e.bytes, 1000);
    EXPECT_NEAR(e.timestamp_s, 0.1 * i, kGridPeriodS + 1e-6);
    if (i > 0) {
      EXPECT_GT(e.timestamp_s, m->frames[i - 1].timestamp_s);
      EXPECT_GT(e.source_frame_number, m->frames[i - 1].source_frame_number);
    }
  }
  // Exactly the frames plus the manifest were written.
  std::vector<std::string> keys = AllKeys(store.get());
  EXPECT_EQ(keys.size(), m->frames.size() + 1);
  EXPECT_EQ(keys.back(), "videos/v1/manifest.json");

  absl::StatusOr<FrameManifest> back = ReadFrameManifest(store.get(), "videos/v1");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(FrameManifestToJson(*back), FrameManifestToJson(*m));
  EXPECT_EQ(back->source.sha256, m->source.sha256);
  EXPECT_EQ(back->frames.back().key, m->frames.back().key);

  absl::StatusOr<cv::Mat> frame = LoadFrame(store.get(), back->frames[3]);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->cols, 360);
  EXPECT_EQ(frame->type(), CV_8UC3);

  ASSERT_FALSE(fractions.empty());
  EXPECT_DOUBLE_EQ(fractions.back(), 1.0);
  for (size_t i = 1; i < fractions.size(); ++i) EXPECT_GE(fractions[i], fractions[i - 1]);
}

TEST(ExtractFramesTest, SecondGridClipAndEveryFrameOfH264) {
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  absl::StatusOr<FrameManifest> m =
      ExtractFrames(Data("grid/brbk7n.mpg"), store.get(), "a", IngestOptions(), nullptr, {});
  ASSERT_TRUE(m.ok()) << m.status();
  // The default 30 fps is above the clip's 25: every frame.
  EXPECT_EQ(static_cast<int>(m->frames.size()), kGridFrames);

  IngestOptions every;
  every.extract_fps = 0;
  m = ExtractFrames(Data("media/grid_h264.mp4"), store.get(), "b", every, nullptr, {});
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->frames.size(), static_cast<size_t>(kGridFrames));
  // The last frames come out of the decoder's reorder buffer; their times must still advance.
  EXPECT_NEAR(m->frames.back().timestamp_s, (kGridFrames - 1) * kGridPeriodS, 1e-3);
  EXPECT_EQ(m->frames.back().source_frame_number, kGridFrames - 1);
}

TEST(ExtractFramesTest, MaxFramesSpreadsSamplesOverWholeClip) {
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  IngestOptions o;
  o.max_frames = 12;
  absl::StatusOr<FrameManifest> m =
      ExtractFrames(Data("grid/bbaf2n.mpg"), store.get(), "v", o, nullptr, {});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->frames.size(), 12u);
  EXPECT_NEAR(m->effective_extract_fps, 4.0, 0.01);
  EXPECT_GT(m->frames.back().timestamp_s, 2.5);
}

TEST(ExtractFramesTest, PngAndDownscale) {
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  IngestOptions o;
  o.image_format = "png";
  o.max_output_long_side = 180;
  o.extract_fps = 2;
  absl::StatusOr<FrameManifest> m =
      ExtractFrames(Data("grid/bbaf2n.mpg"), store.get(), "v", o, nullptr, {});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_NEAR(static_cast<int>(m->frames.size()), 6, kFrameCountSlack);
  EXPECT_THAT(m->frames[0].key, HasSubstr("v/frames/000000.png"));
  absl::StatusOr<cv::Mat> f = LoadFrame(store.get(), m->frames[0]);
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->cols, 180);
  EXPECT_EQ(f->rows, 144);
}

TEST(ExtractFramesTest, RotatedClipsComeOutUprightLikeFfmpegShowsThem) {
  for (int rot : {90, 270}) {
    SCOPED_TRACE(rot);
    const std::string name = "media/portrait_rot" + std::to_string(rot);
    std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
    IngestOptions o;
    o.extract_fps = 0;
    absl::StatusOr<FrameManifest> m =
        ExtractFrames(Data(name + ".mp4"), store.get(), "p", o, nullptr, {});
    ASSERT_TRUE(m.ok()) << m.status();
    EXPECT_EQ(m->source.rotation_cw_deg, rot);
    ASSERT_EQ(m->frames.size(), 25u);
    EXPECT_EQ(m->frames[0].width, 288);
    EXPECT_EQ(m->frames[0].height, 360);
    absl::StatusOr<cv::Mat> ours = LoadFrame(store.get(), m->frames[0]);
    ASSERT_TRUE(ours.ok()) << ours.status();
    const cv::Mat ref = cv::imread(Data(name + "_ref0.jpg"));
    ASSERT_EQ(ref.size(), ours->size());
    EXPECT_LT(MeanAbsDiff(*ours, ref), kMaxRotatedMeanAbsDiff);
    // The check can fail: the frame turned the other way round is far from the reference.
    cv::Mat flipped;
    cv::rotate(*ours, flipped, cv::ROTATE_180);
    EXPECT_GT(MeanAbsDiff(flipped, ref), kMinWrongRotationMeanAbsDiff);
  }
}

TEST(ExtractFramesTest, CancellationReturnsCancelledAndLeavesNoObjects) {
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  CancelToken cancel;
  int calls = 0;
  ProgressFn progress = [&](double, const std::string&) {
    if (++calls == 5) cancel.Cancel();
  };
  absl::StatusOr<FrameManifest> m = ExtractFrames(Data("grid/bbaf2n.mpg"), store.get(), "v",
                                                  IngestOptions(), &cancel, progress);
  EXPECT_EQ(m.status().code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(calls, 5);  // stopped at the next frame, not at the end of the clip
  EXPECT_THAT(AllKeys(store.get()), ::testing::IsEmpty());

  m = ExtractFrames(Data("grid/bbaf2n.mpg"), store.get(), "v", IngestOptions(), &cancel, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kCancelled);
  EXPECT_THAT(AllKeys(store.get()), ::testing::IsEmpty());
}

// Delegates to a real store but fails every write after the first `ok_writes`.
class FailingStore : public ObjectStore {
 public:
  FailingStore(ObjectStore* inner, int ok_writes) : inner_(inner), ok_writes_(ok_writes) {}
  absl::StatusOr<std::unique_ptr<ObjectWriter>> NewWriter(absl::string_view key,
                                                          const WriteOptions& o) override {
    if (writes_++ >= ok_writes_) return absl::UnavailableError("disk went away");
    return inner_->NewWriter(key, o);
  }
  absl::StatusOr<std::unique_ptr<ObjectReader>> NewReader(absl::string_view key,
                                                          ByteRange range) override {
    return inner_->NewReader(key, range);
  }
  absl::StatusOr<ObjectInfo> Stat(absl::string_view key) override { return inner_->Stat(key); }
  absl::StatusOr<ListResult> List(absl::string_view prefix, int page_size,
                                  absl::string_view token) override {
    return inner_->List(prefix, page_size, token);
  }
  absl::Status Delete(absl::string_view key, const WriteOptions& o) override {
    return inner_->Delete(key, o);
  }

 private:
  ObjectStore* inner_;
  int ok_writes_;
  int writes_ = 0;
};

TEST(ExtractFramesTest, FailureMidwayDeletesWhatWasWritten) {
  std::unique_ptr<ObjectStore> inner = NewMemoryObjectStore();
  FailingStore store(inner.get(), 7);
  absl::StatusOr<FrameManifest> m =
      ExtractFrames(Data("grid/bbaf2n.mpg"), &store, "v", IngestOptions(), nullptr, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(m.status().message(), HasSubstr("storing frame v/frames/000007.jpg"));
  EXPECT_THAT(m.status().message(), HasSubstr("disk went away"));
  EXPECT_THAT(AllKeys(inner.get()), ::testing::IsEmpty());

  // Truncation is only known at the end of decoding, after frames were stored.
  std::unique_ptr<ObjectStore> store2 = NewMemoryObjectStore();
  m = ExtractFrames(Data("media/truncated.mp4"), store2.get(), "t", IngestOptions(), nullptr,
                    {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr("truncated"));
  EXPECT_THAT(AllKeys(store2.get()), ::testing::IsEmpty());
}

TEST(ExtractFramesTest, RefusesNonEmptyPrefixAndKeepsExistingObjects) {
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  ASSERT_TRUE(store->Put("v/frames/000000.jpg", "old").ok());
  absl::StatusOr<FrameManifest> m =
      ExtractFrames(Data("grid/bbaf2n.mpg"), store.get(), "v", IngestOptions(), nullptr, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(m.status().message(), HasSubstr("already holds objects"));
  EXPECT_EQ(*store->Get("v/frames/000000.jpg"), "old");

  m = ExtractFrames(Data("grid/bbaf2n.mpg"), store.get(), "../escape", IngestOptions(), nullptr,
                    {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr(".."));
  EXPECT_EQ(AllKeys(store.get()).size(), 1u);
}

TEST(ExtractFramesFromObjectTest, StreamsUploadFromFsStoreAndCleansScratch) {
  TempDir root, scratch;
  FsObjectStoreOptions fo;
  fo.root = root.path() + "/store";
  fo.fsync = false;
  absl::StatusOr<std::unique_ptr<ObjectStore>> store = NewFsObjectStore(fo);
  ASSERT_TRUE(store.ok()) << store.status();
  const std::string bytes = ReadFile(Data("grid/bbaf2n.mpg"));
  ASSERT_TRUE((*store)->Put("uploads/u1/video.mpg", bytes).ok());

  absl::StatusOr<FrameManifest> m = ExtractFramesFromObject(
      store->get(), "uploads/u1/video.mpg", scratch.path(), "videos/u1", IngestOptions(),
      nullptr, {});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->source.source, "uploads/u1/video.mpg");
  EXPECT_EQ(m->source.sha256, Sha256Hex(bytes));
  EXPECT_EQ(static_cast<int>(m->frames.size()), kGridFrames);
  EXPECT_TRUE(std::filesystem::is_empty(scratch.path()));
  absl::StatusOr<FrameManifest> back = ReadFrameManifest(store->get(), "videos/u1");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->frames.size(), m->frames.size());

  // Too large: rejected before downloading anything.
  IngestOptions small;
  small.max_bytes = 256 << 10;
  m = ExtractFramesFromObject(store->get(), "uploads/u1/video.mpg", scratch.path(), "x", small,
                              nullptr, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr("file is 452.6 kB; limit is 256 KiB"));
  EXPECT_TRUE(std::filesystem::is_empty(scratch.path()));

  // A bad upload fails after the download, and still cleans the scratch file.
  ASSERT_TRUE((*store)->Put("uploads/u2/clip.mp4", ReadFile(Data("media/truncated.mp4"))).ok());
  m = ExtractFramesFromObject(store->get(), "uploads/u2/clip.mp4", scratch.path(), "y",
                              IngestOptions(), nullptr, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr("truncated"));
  EXPECT_TRUE(std::filesystem::is_empty(scratch.path()));

  m = ExtractFramesFromObject(store->get(), "uploads/missing.mp4", scratch.path(), "z",
                              IngestOptions(), nullptr, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(m.status().message(), HasSubstr("opening uploaded video uploads/missing.mp4"));
}

TEST(FrameManifestTest, ReadErrors) {
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  absl::StatusOr<FrameManifest> m = ReadFrameManifest(store.get(), "nothing");
  EXPECT_EQ(m.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(m.status().message(), HasSubstr("nothing/manifest.json"));

  ASSERT_TRUE(store->Put("bad/manifest.json", "{\"version\": 1, \"prefix\": 3}").ok());
  m = ReadFrameManifest(store.get(), "bad");
  EXPECT_EQ(m.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(m.status().message(), HasSubstr("malformed frame manifest"));

  EXPECT_THAT(FrameManifestFromJson("{\"version\": 7}").status().message(),
              HasSubstr("version 7 is not supported"));

  FrameEntry e;
  e.key = "img.jpg";
  e.width = 10;
  e.height = 10;
  ASSERT_TRUE(store->Put("img.jpg", "not an image").ok());
  absl::StatusOr<cv::Mat> f = LoadFrame(store.get(), e);
  EXPECT_EQ(f.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(f.status().message(), HasSubstr("not a decodable image"));
}

}  // namespace
}  // namespace avatar::media

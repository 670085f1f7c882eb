// Ingest throughput (decode + rotate/sample + JPEG encode + store, frames stored per second)
// on the committed GRID clip and on a 720p 10 s H.264 clip generated into /tmp with ffmpeg.
// Run: media_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include <benchmark/benchmark.h>

#include "absl/strings/str_cat.h"
#include "common/media/video_ingest.h"
#include "common/objstore/memory_object_store.h"

namespace avatar::media {
namespace {

std::string GridClip() { return std::string(AVATAR_SOURCE_DIR) + "/tests/data/grid/bbaf2n.mpg"; }

// A 1280x720, 30 fps, 10 s (300 frames) H.264 clip made once per process, removed at exit.
class Generated720p {
 public:
  Generated720p()
      : path_(absl::StrCat(std::filesystem::temp_directory_path().string(),
                           "/avatar_media_bench_720p_", getpid(), ".mp4")) {
    const std::string cmd = absl::StrCat(
        "ffmpeg -hide_banner -loglevel error -y -nostdin -f lavfi "
        "-i testsrc2=size=1280x720:rate=30 -t 10 -c:v libx264 -preset veryfast "
        "-pix_fmt yuv420p ", path_);
    ok_ = std::system(cmd.c_str()) == 0;
  }
  ~Generated720p() {
    std::error_code ec;
    std::filesystem::remove(path_, ec);
  }
  bool ok() const { return ok_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  bool ok_ = false;
};

const Generated720p& Clip720p() {
  static const Generated720p clip;  // destroyed (file removed) at exit
  return clip;
}

void RunIngest(benchmark::State& state, const std::string& path) {
  IngestOptions options;
  options.extract_fps = static_cast<double>(state.range(0));  // 0 = every frame
  int64_t frames = 0, decoded = 0;
  for (auto _ : state) {
    std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
    absl::StatusOr<FrameManifest> m =
        ExtractFrames(path, store.get(), "bench", options, nullptr, {});
    if (!m.ok()) {
      state.SkipWithError(std::string(m.status().message()).c_str());
      return;
    }
    frames += static_cast<int64_t>(m->frames.size());
    decoded += m->source.decoded_frames;
  }
  state.counters["stored_fps"] =
      benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
  state.counters["decoded_fps"] =
      benchmark::Counter(static_cast<double>(decoded), benchmark::Counter::kIsRate);
}

void BM_IngestGrid(benchmark::State& state) { RunIngest(state, GridClip()); }

void BM_Ingest720p(benchmark::State& state) {
  if (!Clip720p().ok()) {
    state.SkipWithError("ffmpeg could not generate the 720p clip");
    return;
  }
  RunIngest(state, Clip720p().path());
}

void BM_ProbeGrid(benchmark::State& state) {
  IngestOptions options;
  for (auto _ : state) {
    absl::StatusOr<VideoProbe> p = ProbeVideo(GridClip(), options);
    if (!p.ok()) {
      state.SkipWithError(std::string(p.status().message()).c_str());
      return;
    }
    benchmark::DoNotOptimize(p->facts.decoded_frames);
  }
}

// Arg: extract_fps (0 = every frame).
BENCHMARK(BM_IngestGrid)->Arg(10)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Ingest720p)->Arg(10)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ProbeGrid)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace avatar::media

BENCHMARK_MAIN();

// Face-analysis throughput (frames/s, decode included) on a GRID clip as-is (360x288
// MPEG-1) and re-encoded with ffmpeg into /tmp as 360p (640x360) and 720p (1280x720) H.264,
// with and without tracking. Run: face_bench (from the repo root).
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>

#include "absl/strings/str_cat.h"
#include "benchmark/benchmark.h"
#include "common/face/analyze_file.h"
#include "common/face/face_model_impl.h"
#include "common/face/pose_fit.h"
#include "opencv2/imgproc.hpp"
#include "opencv2/videoio.hpp"

namespace avatar::face {
namespace {

const std::string kGridClip = std::string(AVATAR_SOURCE_DIR) + "/tests/data/grid/bbaf2n.mpg";

// The clip at a given frame size: the face scaled with the frame height, pillarboxed.
std::string Clip(int height) {
  if (height == 0) return kGridClip;
  static std::map<int, std::string>* made = new std::map<int, std::string>;
  auto it = made->find(height);
  if (it != made->end()) return it->second;
  const int width = height * 16 / 9, inner = height * 360 / 288;
  const std::string out = absl::StrCat("/tmp/face_bench_", height, "p.mp4");
  const std::string cmd = absl::StrCat("ffmpeg -loglevel error -y -i ", kGridClip, " -an -vf scale=", inner, ":",
                                       height, ",pad=", width, ":", height, ":", (width - inner) / 2,
                                       ":0 -c:v libx264 -preset veryfast -crf 20 -pix_fmt yuv420p ", out);
  if (std::system(cmd.c_str()) != 0) return "";
  (*made)[height] = out;
  return out;
}

std::shared_ptr<const FaceModel> Model() {
  static auto* model = new std::shared_ptr<const FaceModel>(*FaceModel::Load());
  return *model;
}

// range(0): frame height (0 = GRID original 360x288), range(1): tracking on/off.
void BM_AnalyzeVideo(benchmark::State& state) {
  const std::string path = Clip(static_cast<int>(state.range(0)));
  if (path.empty()) {
    state.SkipWithError("ffmpeg failed to make the clip");
    return;
  }
  AnalyzeOptions options;
  options.analyzer.track = state.range(1) != 0;
  const std::shared_ptr<const FaceModel> model = Model();  // loaded outside the timing
  int64_t frames = 0, usable = 0;
  for (auto _ : state) {
    absl::StatusOr<std::vector<FrameAnalysis>> r = AnalyzeFile(path, options, model);
    if (!r.ok()) {
      state.SkipWithError(std::string(r.status().message()).c_str());
      return;
    }
    frames += r->size();
    for (const FrameAnalysis& f : *r) usable += f.dropped == DropReason::kNone;
  }
  state.counters["fps"] = benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
  state.counters["usable_pct"] = 100.0 * usable / std::max<int64_t>(1, frames);
}
BENCHMARK(BM_AnalyzeVideo)
    ->ArgNames({"height", "track"})
    ->ArgsProduct({{0, 360, 720}, {1, 0}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime()  // decode threads included
    ->Iterations(3);

// Decode alone, to separate it from analysis.
void BM_DecodeOnly(benchmark::State& state) {
  const std::string path = Clip(static_cast<int>(state.range(0)));
  int64_t frames = 0;
  for (auto _ : state) {
    cv::VideoCapture cap(path, cv::CAP_FFMPEG);
    cv::Mat f;
    while (cap.read(f)) ++frames;
  }
  state.counters["fps"] = benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_DecodeOnly)->ArgName("height")->Arg(0)->Arg(360)->Arg(720)->Unit(benchmark::kMillisecond)->UseRealTime();

// The per-frame pieces on one GRID frame: what tracking costs vs detection.
cv::Mat GridGray() {
  cv::VideoCapture cap(kGridClip, cv::CAP_FFMPEG);
  cv::Mat f, g;
  for (int i = 0; i < 10; ++i) cap.read(f);
  cv::cvtColor(f, g, cv::COLOR_BGR2GRAY);
  return g;
}

void BM_Detect320(benchmark::State& state) {
  const cv::Mat g = GridGray();
  dlib::frontal_face_detector det = Model()->impl().detector_prototype;
  const double scale = 320.0 / std::max(g.cols, g.rows);
  for (auto _ : state) benchmark::DoNotOptimize(DetectFaces(det, g, cv::Rect(0, 0, g.cols, g.rows), scale, 0));
}
BENCHMARK(BM_Detect320)->Unit(benchmark::kMillisecond);

void BM_ShapePredictor(benchmark::State& state) {
  const cv::Mat g = GridGray();
  dlib::frontal_face_detector det = Model()->impl().detector_prototype;
  const std::vector<Detection> d = DetectFaces(det, g, cv::Rect(0, 0, g.cols, g.rows), 1.0, 0);
  if (d.empty()) {
    state.SkipWithError("no face");
    return;
  }
  for (auto _ : state) benchmark::DoNotOptimize(PredictLandmarks(Model()->impl().predictor, g, d[0].box));
}
BENCHMARK(BM_ShapePredictor)->Unit(benchmark::kMicrosecond);

void BM_FitPose(benchmark::State& state) {
  const FaceTemplate t = StandInFaceTemplate();
  Landmarks2d lm;
  const WeakPerspectivePose pose{5, 20, 3, 1.6, {180, 140}};
  for (int i = 0; i < kNumLandmarks; ++i) lm[i] = ProjectWeakPerspective(pose, t.markers_head[i]);
  for (auto _ : state) benchmark::DoNotOptimize(FitPose(lm, t));
}
BENCHMARK(BM_FitPose)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace avatar::face

BENCHMARK_MAIN();

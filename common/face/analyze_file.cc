// AnalyzeFile / AnalyzeToJson (see analyze_file.h).
#include "common/face/analyze_file.h"

#include <exception>
#include <filesystem>
#include <map>

#include "absl/strings/str_cat.h"
#include "nlohmann/json.hpp"
#include "opencv2/core.hpp"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/videoio.hpp"

namespace avatar::face {

absl::Status AnalyzeOptions::Validate() const {
  if (max_frames < 0) return absl::InvalidArgumentError("AnalyzeOptions.max_frames must be >= 0");
  if (frame_stride < 1) return absl::InvalidArgumentError("AnalyzeOptions.frame_stride must be >= 1");
  return analyzer.Validate();
}

absl::StatusOr<std::vector<FrameAnalysis>> AnalyzeFile(const std::string& path,
                                                       const AnalyzeOptions& options,
                                                       std::shared_ptr<const FaceModel> model,
                                                       const FaceTemplate* face_template,
                                                       const CancelToken* cancel,
                                                       const ProgressFn& progress) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat("no such file: '", path, "'"));
  }
  if (std::filesystem::file_size(path, ec) == 0) {
    return absl::InvalidArgumentError(absl::StrCat("'", path, "' is empty"));
  }
  if (!model) {
    absl::StatusOr<std::shared_ptr<const FaceModel>> loaded = FaceModel::Load(options.model_path);
    if (!loaded.ok()) return loaded.status();
    model = *std::move(loaded);
  }
  FaceAnalyzer analyzer(model, face_template ? *face_template : StandInFaceTemplate(), options.analyzer);
  if (absl::Status s = analyzer.Validate(); !s.ok()) return s;
  std::vector<FrameAnalysis> frames;
  try {
    if (cv::haveImageReader(path)) {
      const cv::Mat image = cv::imread(path, cv::IMREAD_UNCHANGED);
      if (!image.empty()) {
        absl::StatusOr<FrameAnalysis> f = analyzer.Analyze(image, 0);
        if (!f.ok()) return f.status();
        if (f->dropped == DropReason::kNoFace && options.diagnose_rotated_stills) {
          constexpr struct { cv::RotateFlags flag; const char* name; } kRotations[] = {
              {cv::ROTATE_90_CLOCKWISE, "90 degrees clockwise"},
              {cv::ROTATE_90_COUNTERCLOCKWISE, "90 degrees counter-clockwise"},
              {cv::ROTATE_180, "180 degrees"}};
          for (const auto& r : kRotations) {
            cv::Mat rotated;
            cv::rotate(image, rotated, r.flag);
            FaceAnalyzer probe(model, analyzer.face_template(), options.analyzer);
            absl::StatusOr<FrameAnalysis> g = probe.Analyze(rotated, 0);
            if (g.ok() && g->has_landmarks) {
              if (!f->note.empty()) f->note += "; ";
              f->note += absl::StrCat("a face is found when the image is rotated ", r.name,
                                      ": check the file's orientation");
              break;
            }
          }
        }
        frames.push_back(*std::move(f));
        if (progress) progress(1.0, "analysed 1 image");
        return frames;
      }
    }
    cv::VideoCapture cap(path, cv::CAP_FFMPEG);
    if (!cap.isOpened()) {
      return absl::InvalidArgumentError(
          absl::StrCat("'", path, "' is neither an image OpenCV can read nor a video FFmpeg can open"));
    }
    const double total = cap.get(cv::CAP_PROP_FRAME_COUNT);
    cv::Mat frame;
    for (int index = 0;; ++index) {
      if (cancel != nullptr) {
        if (absl::Status s = cancel->Check(); !s.ok()) return s;
      }
      if (!cap.read(frame) || frame.empty()) break;
      if (index % options.frame_stride != 0) continue;
      absl::StatusOr<FrameAnalysis> f = analyzer.Analyze(frame, index);
      if (!f.ok()) return f.status();
      frames.push_back(*std::move(f));
      if (progress && total > 0 && index % 25 == 0) {
        progress(std::min(1.0, index / total), absl::StrCat("analysed frame ", index));
      }
      if (options.max_frames > 0 && static_cast<int>(frames.size()) >= options.max_frames) break;
    }
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("decoding '", path, "' failed: ", e.what()));
  }
  if (frames.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("'", path, "' has no decodable frames"));
  }
  if (progress) progress(1.0, absl::StrCat("analysed ", frames.size(), " frames"));
  return frames;
}

std::string DropSummary(const std::vector<FrameAnalysis>& frames) {
  std::map<DropReason, int> counts;
  for (const FrameAnalysis& f : frames) ++counts[f.dropped];
  std::string out = absl::StrCat(frames.size(), " frames: ", counts[DropReason::kNone], " usable");
  for (const auto& [reason, n] : counts) {
    if (reason != DropReason::kNone && n > 0) absl::StrAppend(&out, ", ", DropReasonName(reason), " ", n);
  }
  return out;
}

absl::Status RequireUsableFace(const std::string& source, const std::vector<FrameAnalysis>& frames) {
  for (const FrameAnalysis& f : frames) {
    if (f.dropped == DropReason::kNone) return absl::OkStatus();
  }
  return absl::FailedPreconditionError(
      absl::StrCat("no usable face in '", source, "': ", DropSummary(frames)));
}

std::string FramesToJson(const std::string& source, const std::string& template_name,
                         const std::vector<FrameAnalysis>& frames, bool details) {
  nlohmann::json doc;
  doc["source"] = source;
  doc["template"] = template_name;
  nlohmann::json arr = nlohmann::json::array();
  for (const FrameAnalysis& f : frames) {
    nlohmann::json j;
    j["frame"] = f.frame_index;
    nlohmann::json lm = nlohmann::json::array();
    if (f.has_landmarks) {
      for (const auto& p : f.landmarks) lm.push_back({p.x(), p.y()});
    }
    j["landmarks"] = lm;
    if (f.has_landmarks) {
      j["pitch_deg"] = f.features.pitch_deg;
      j["yaw_deg"] = f.features.yaw_deg;
      j["lighting"] = f.features.lighting;
    } else {
      j["pitch_deg"] = nullptr;
      j["yaw_deg"] = nullptr;
      j["lighting"] = nlohmann::json::array();
    }
    j["dropped"] = std::string(DropReasonName(f.dropped));
    if (details) {
      j["tracked"] = f.tracked;
      j["note"] = f.note;
      if (f.has_landmarks) {
        j["roll_deg"] = f.features.roll_deg;
        j["pose_rms_residual_mm"] = f.features.pose_rms_residual;
        j["sharpness"] = f.sharpness;
        j["face_box"] = {f.face_box.x, f.face_box.y, f.face_box.width, f.face_box.height};
      }
    }
    arr.push_back(std::move(j));
  }
  doc["frames"] = std::move(arr);
  return doc.dump();
}

absl::StatusOr<std::string> AnalyzeToJson(const std::string& path, const AnalyzeOptions& options,
                                          const FaceTemplate* face_template) {
  const FaceTemplate stand_in = StandInFaceTemplate();
  const FaceTemplate& t = face_template ? *face_template : stand_in;
  absl::StatusOr<std::vector<FrameAnalysis>> frames = AnalyzeFile(path, options, nullptr, &t);
  if (!frames.ok()) return frames.status();
  return FramesToJson(path, t.name, *frames, options.json_details);
}

}  // namespace avatar::face

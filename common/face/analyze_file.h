// Face analysis of a local image or video file, and its JSON form for
// `avatarctl analyze FILE --json` (the diagnostic entry point; tests use it too).
#ifndef AVATAR_COMMON_FACE_ANALYZE_FILE_H_
#define AVATAR_COMMON_FACE_ANALYZE_FILE_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/face/face_analyzer.h"
#include "common/util/cancel.h"

namespace avatar::face {

struct AnalyzeOptions {
  FaceAnalyzerOptions analyzer;
  std::string model_path = kDefaultShapePredictorPath;
  // Stop after this many analysed frames (0 = all).
  int max_frames = 0;
  // Analyse every N-th decoded frame (1 = all).
  int frame_stride = 1;
  // Photos only: when no face is found, also try the image rotated by 90/180/270 degrees
  // and, if a face appears, say so in the frame's note (a wrong orientation tag is a
  // common cause). The frame stays dropped: landmarks are only reported upright.
  bool diagnose_rotated_stills = true;
  // JSON: also print per-frame detail (roll, residual, sharpness, tracked, note, box).
  bool json_details = true;
  absl::Status Validate() const;
};

// Decodes `path` (any image OpenCV reads, with 16-bit and gray kept as such, or any video
// FFmpeg reads) and analyses each frame with one tracking FaceAnalyzer. model may be null
// (loaded from options.model_path). NOT_FOUND: no file; INVALID_ARGUMENT: not decodable.
absl::StatusOr<std::vector<FrameAnalysis>> AnalyzeFile(
    const std::string& path, const AnalyzeOptions& options,
    std::shared_ptr<const FaceModel> model = nullptr, const FaceTemplate* face_template = nullptr,
    const CancelToken* cancel = nullptr, const ProgressFn& progress = {});

// "75 frames: 70 usable, no_face 5" style summary of drop reasons.
std::string DropSummary(const std::vector<FrameAnalysis>& frames);
// FAILED_PRECONDITION ("no usable face in '<source>': <summary>") when no frame is usable;
// what the curate stage returns for a video with nobody in it.
absl::Status RequireUsableFace(const std::string& source, const std::vector<FrameAnalysis>& frames);

// One JSON document: {"source": path, "template": name, "frames": [{"frame", "landmarks"
// (68 [x, y] source pixels, [] when none), "pitch_deg", "yaw_deg", "lighting" (36),
// "dropped" ("" or a DropReasonName), ...details}]}.
std::string FramesToJson(const std::string& source, const std::string& template_name,
                         const std::vector<FrameAnalysis>& frames, bool details = true);

// face_template: null = StandInFaceTemplate(). The pipeline should pass the template
// head's markers (FaceTemplateFromHeadMarkers) so real-frame poses share the renders'
// definition of frontal (the two differ by a ~6-8 deg pitch offset on real faces).
absl::StatusOr<std::string> AnalyzeToJson(const std::string& path, const AnalyzeOptions& options,
                                          const FaceTemplate* face_template = nullptr);

}  // namespace avatar::face

#endif  // AVATAR_COMMON_FACE_ANALYZE_FILE_H_

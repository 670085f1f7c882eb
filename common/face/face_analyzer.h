// Per-frame face analysis of a video or photo: dlib HOG detection on a downscaled frame,
// 68-point landmarks, tracking between frames from the previous landmarks, main-subject
// choice, per-frame drop reasons, features (features.h) and optional aligned crops.
#ifndef AVATAR_COMMON_FACE_FACE_ANALYZER_H_
#define AVATAR_COMMON_FACE_FACE_ANALYZER_H_

#include <memory>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/face/aligned_crop.h"
#include "common/face/face_template.h"
#include "common/face/features.h"
#include "opencv2/core.hpp"

namespace avatar::face {

inline constexpr char kDefaultShapePredictorPath[] =
    "/usr/share/dlib/shape_predictor_68_face_landmarks.dat";

// Why a frame is not used. Frames with kNone are usable.
enum class DropReason {
  kNone = 0,
  kNoFace,             // no face detected (or the track was lost and nothing re-found)
  kFaceTooSmall,       // face box (or the whole frame) smaller than min_face_px
  kMultipleFaces,      // several faces and none clearly the subject
  kTooBlurred,         // sharpness (variance of Laplacian on the face crop) too low
  kLandmarksUnstable,  // landmarks do not fit the 3D template (pose residual too high)
};
// "" for kNone, else "no_face", "face_too_small", "multiple_faces", "too_blurred",
// "landmarks_unstable" (stable names: manifests and `avatarctl analyze --json` use them).
absl::string_view DropReasonName(DropReason reason);

// The loaded dlib models (HOG detector + 68-point shape predictor, ~100 MB, ~1 s to load).
// Immutable after Load(); share one across analyzers and threads.
class FaceModel {
 public:
  // NOT_FOUND if the file is missing, INVALID_ARGUMENT if it is not a dlib shape predictor
  // with 68 parts.
  static absl::StatusOr<std::shared_ptr<const FaceModel>> Load(
      const std::string& shape_predictor_path = kDefaultShapePredictorPath);
  ~FaceModel();

  struct Impl;
  const Impl& impl() const { return *impl_; }

 private:
  FaceModel();
  std::unique_ptr<Impl> impl_;
};

struct FaceAnalyzerOptions {
  // Detection runs on the frame resized so its longer side is this many pixels (HOG is the
  // cost: ~O(pixels)); faces must then be >= ~80 px at that scale.
  int detect_long_side_px = 320;
  // When nothing is found at detect_long_side_px and there is no track, detection is
  // retried at this long side (faces down to ~80/640 of the frame), at most once every
  // redetect_every_frames frames so faceless stretches stay cheap. 0 = off.
  int fallback_detect_long_side_px = 640;
  // Small frames are upscaled for detection by at most this factor.
  double max_detect_upscale = 2.0;
  // Track between frames from the previous landmarks instead of detecting every frame.
  bool track = true;
  // Re-detect (near the track) every N frames even when tracking looks fine.
  int redetect_every_frames = 10;
  // Re-detect when the box implied by the new landmarks moved/resized by more than this
  // (fraction of the box side + |log size ratio|) after refinement.
  double max_track_drift = 0.08;
  // Face box side (source pixels) below which a frame is dropped as face_too_small.
  double min_face_px = 40.0;
  // Variance of the Laplacian on the 128 px gray aligned crop below which a frame is
  // dropped as too_blurred. GRID's MPEG-1 frames score >= 160, a portrait ~1600, a GRID
  // frame after a sigma-4 px Gaussian blur ~5 (face_analyzer_test.cc).
  double min_sharpness = 15.0;
  // RMS residual (mm) of the pose fit over the 13 stable landmarks above which landmarks
  // are unstable (not a plausible face). Real faces fit to ~1-4 mm.
  double max_pose_residual_mm = 8.0;
  // With no track, the largest face must be this much larger (area) than the next one.
  double subject_dominance_ratio = 1.5;
  // dlib HOG detection threshold (0 = dlib's default; higher = fewer false faces).
  double detection_threshold = 0.0;
  // If > 0 (64, 128, 256 or 384), each analysed frame keeps an aligned crop of this size.
  int crop_size_px = 0;
  absl::Status Validate() const;
};

struct FrameAnalysis {
  int frame_index = 0;
  DropReason dropped = DropReason::kNoFace;
  std::string note;  // input conversions and detail for the drop reason ("" if none)
  bool has_landmarks = false;  // landmarks may exist on dropped frames (blurred, small)
  Landmarks2d landmarks{};     // source-image pixels
  cv::Rect2d face_box;         // source pixels; dlib detector-box convention
  bool tracked = false;        // landmarks came from the tracker, not a fresh detection
  double sharpness = 0.0;
  FaceFeatures features;       // valid when has_landmarks
  std::optional<AlignedCrop> crop;  // when options.crop_size_px > 0 and has_landmarks
};

// Analyses the frames of one video in order (stateful: the track). Not thread-safe; use
// one analyzer per video, sharing the FaceModel.
class FaceAnalyzer {
 public:
  FaceAnalyzer(std::shared_ptr<const FaceModel> model, FaceTemplate face_template,
               FaceAnalyzerOptions options = {});
  ~FaceAnalyzer();
  // Options or template invalid => the first Analyze returns that error.
  absl::Status Validate() const;

  // Any image type (8/16-bit, float, gray/BGR/BGRA; see NormalizeImage). Errors only for
  // unusable input (empty image): faceless frames are results with a drop reason.
  absl::StatusOr<FrameAnalysis> Analyze(const cv::Mat& frame, int frame_index);
  // Forget the track (e.g. at a cut or a new video).
  void Reset();

  const FaceTemplate& face_template() const { return template_; }
  const FaceAnalyzerOptions& options() const { return options_; }

 private:
  struct State;
  // Pose residual and sharpness checks on tracked landmarks (see Analyze).
  bool TrackLooksLikeAFace(const cv::Mat& gray, const Landmarks2d& landmarks) const;
  std::shared_ptr<const FaceModel> model_;
  FaceTemplate template_;
  FaceAnalyzerOptions options_;
  std::unique_ptr<State> state_;
};

}  // namespace avatar::face

#endif  // AVATAR_COMMON_FACE_FACE_ANALYZER_H_

// FaceAnalyzer: detection schedule, tracking, subject choice and drop reasons.
#include "common/face/face_analyzer.h"

#include <algorithm>
#include <cmath>
#include <exception>

#include "absl/strings/str_cat.h"
#include "common/face/face_model_impl.h"

namespace avatar::face {
namespace {

constexpr int kSharpnessCropPx = 128;  // sharpness is measured on a fixed-size face crop
constexpr double kRoiTargetBoxPx = 110.0;  // face box size for near-track re-detection
constexpr double kMinSubjectIou = 0.2;
constexpr double kDetectableBoxPx = 90.0;  // HOG window 80 px, with margin

double Iou(const cv::Rect2d& a, const cv::Rect2d& b) {
  const double inter = (a & b).area();
  const double uni = a.area() + b.area() - inter;
  return uni > 0 ? inter / uni : 0.0;
}

// Box motion between two boxes: centre shift / side + |log size ratio|.
double BoxDrift(const cv::Rect2d& a, const cv::Rect2d& b) {
  const double side = std::max(1e-9, 0.5 * (a.width + b.width));
  const double dx = (a.x + 0.5 * a.width) - (b.x + 0.5 * b.width);
  const double dy = (a.y + 0.5 * a.height) - (b.y + 0.5 * b.height);
  return std::hypot(dx, dy) / side + std::abs(std::log(std::max(1e-9, a.width) / std::max(1e-9, b.width)));
}

}  // namespace

absl::string_view DropReasonName(DropReason reason) {
  switch (reason) {
    case DropReason::kNone: return "";
    case DropReason::kNoFace: return "no_face";
    case DropReason::kFaceTooSmall: return "face_too_small";
    case DropReason::kMultipleFaces: return "multiple_faces";
    case DropReason::kTooBlurred: return "too_blurred";
    case DropReason::kLandmarksUnstable: return "landmarks_unstable";
  }
  return "unknown";
}

absl::Status FaceAnalyzerOptions::Validate() const {
  if (detect_long_side_px < 64 || detect_long_side_px > 4096) {
    return absl::InvalidArgumentError("FaceAnalyzerOptions.detect_long_side_px must be in [64, 4096]");
  }
  if (!(max_detect_upscale >= 1.0 && max_detect_upscale <= 8.0)) {
    return absl::InvalidArgumentError("FaceAnalyzerOptions.max_detect_upscale must be in [1, 8]");
  }
  if (redetect_every_frames < 1) {
    return absl::InvalidArgumentError("FaceAnalyzerOptions.redetect_every_frames must be >= 1");
  }
  if (!(max_track_drift > 0)) return absl::InvalidArgumentError("FaceAnalyzerOptions.max_track_drift must be > 0");
  if (fallback_detect_long_side_px < 0) {
    return absl::InvalidArgumentError("FaceAnalyzerOptions.fallback_detect_long_side_px must be >= 0");
  }
  if (!(min_face_px >= 0)) return absl::InvalidArgumentError("FaceAnalyzerOptions.min_face_px must be >= 0");
  if (!(min_sharpness >= 0)) return absl::InvalidArgumentError("FaceAnalyzerOptions.min_sharpness must be >= 0");
  if (!(max_pose_residual_mm > 0)) {
    return absl::InvalidArgumentError("FaceAnalyzerOptions.max_pose_residual_mm must be > 0");
  }
  if (!(subject_dominance_ratio >= 1.0)) {
    return absl::InvalidArgumentError("FaceAnalyzerOptions.subject_dominance_ratio must be >= 1");
  }
  if (crop_size_px != 0 && !IsSupportedCropSize(crop_size_px)) {
    return absl::InvalidArgumentError(absl::StrCat("FaceAnalyzerOptions.crop_size_px ", crop_size_px,
                                                   " is not 0, 64, 128, 256 or 384"));
  }
  return absl::OkStatus();
}

struct FaceAnalyzer::State {
  dlib::frontal_face_detector detector;
  bool has_track = false;
  Landmarks2d track_landmarks{};
  cv::Rect2d track_box;
  int frames_since_detect = 0;
  int frames_since_fallback = 1 << 20;  // frames since the last fallback-scale detection
  // The subject's last known box (kept after the track is lost) to re-acquire the same
  // person when several faces are visible.
  bool has_subject = false;
  cv::Rect2d subject_box;
};

FaceAnalyzer::FaceAnalyzer(std::shared_ptr<const FaceModel> model, FaceTemplate face_template,
                           FaceAnalyzerOptions options)
    : model_(std::move(model)),
      template_(std::move(face_template)),
      options_(std::move(options)),
      state_(std::make_unique<State>()) {
  if (model_) state_->detector = model_->impl().detector_prototype;
}

FaceAnalyzer::~FaceAnalyzer() = default;

absl::Status FaceAnalyzer::Validate() const {
  if (!model_) return absl::FailedPreconditionError("FaceAnalyzer: no FaceModel loaded");
  if (absl::Status s = options_.Validate(); !s.ok()) return s;
  return template_.Validate();
}

void FaceAnalyzer::Reset() {
  State& s = *state_;
  s.has_track = false;
  s.has_subject = false;
  s.frames_since_detect = 0;
  s.frames_since_fallback = 1 << 20;
}

bool FaceAnalyzer::TrackLooksLikeAFace(const cv::Mat& gray, const Landmarks2d& lm) const {
  absl::StatusOr<PoseFitResult> pose = FitPose(lm, template_);
  if (!pose.ok() || pose->rms_residual > options_.max_pose_residual_mm) return false;
  absl::StatusOr<AlignedCrop> crop = MakeAlignedCrop(gray, lm, template_, CropOptions{kSharpnessCropPx, 1.5});
  return crop.ok() && LaplacianVariance(crop->image) >= options_.min_sharpness;
}

absl::StatusOr<FrameAnalysis> FaceAnalyzer::Analyze(const cv::Mat& frame, int frame_index) {
  if (absl::Status s = Validate(); !s.ok()) return s;
  FrameAnalysis out;
  out.frame_index = frame_index;
  cv::Mat bgr, gray;
  if (absl::Status s = NormalizeImage(frame, &bgr, &gray, &out.note); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("frame ", frame_index, ": ", s.message()));
  }
  auto add_note = [&out](const std::string& s) {
    if (!out.note.empty()) out.note += "; ";
    out.note += s;
  };
  State& st = *state_;
  if (std::min(gray.cols, gray.rows) < options_.min_face_px || std::min(gray.cols, gray.rows) < 16) {
    out.dropped = DropReason::kFaceTooSmall;
    add_note(absl::StrCat("frame ", gray.cols, "x", gray.rows, " is smaller than the minimum face (",
                          options_.min_face_px, " px)"));
    Reset();
    return out;
  }
  const FaceModel::Impl& model = model_->impl();
  ++st.frames_since_fallback;
  try {
    // 1. Track from the previous landmarks.
    const bool had_track = st.has_track;
    bool have = false;
    Landmarks2d lm;
    cv::Rect2d box;
    if (options_.track && st.has_track) {
      box = st.track_box;
      double drift = 0;
      for (int iter = 0; iter < 2; ++iter) {
        lm = PredictLandmarks(model.predictor, gray, box);
        const cv::Rect2d next = BoxFromLandmarks(lm);
        drift = BoxDrift(next, box);
        box = next;
        if (drift < 0.5 * options_.max_track_drift) break;
      }
      have = drift <= options_.max_track_drift && box.width > 0;
      ++st.frames_since_detect;
      if (!have) {
        add_note("track drifted; re-detected");
      } else if (!TrackLooksLikeAFace(gray, lm)) {
        // The tracker can settle on background when the face leaves its box (a cut, a fast
        // move): blur-flat or un-face-like landmarks send it back to detection now.
        have = false;
        add_note("track lost its face; re-detected");
      }
    }
    // 2. Detect: when there is no track, it drifted, or periodically.
    const bool detect = !have || st.frames_since_detect >= options_.redetect_every_frames;
    if (detect) {
      std::vector<Detection> dets;
      const double long_side = std::max(gray.cols, gray.rows);
      double full_scale = std::min(options_.detect_long_side_px / long_side, options_.max_detect_upscale);
      if (st.has_subject && st.subject_box.width > 0) {
        // The subject's size is known: scan the whole frame at a scale where that face is
        // detectable (~90 px), within the fallback resolution.
        const double fallback_cap = std::max(options_.fallback_detect_long_side_px, options_.detect_long_side_px) /
                                    long_side;
        full_scale = std::max(full_scale, std::min({kDetectableBoxPx / st.subject_box.width, fallback_cap,
                                                    options_.max_detect_upscale}));
      }
      const cv::Rect2d near = have ? box : (st.has_track ? st.track_box : cv::Rect2d());
      if (options_.track && near.width > 0) {
        // Near the track: a region 2.4x the box, scaled so the face is ~110 px (HOG window
        // 80 px), far cheaper than the whole frame.
        const double side = 2.4 * near.width;
        const cv::Rect roi(static_cast<int>(near.x + 0.5 * near.width - 0.5 * side),
                           static_cast<int>(near.y + 0.5 * near.height - 0.5 * side),
                           static_cast<int>(side), static_cast<int>(side));
        const double scale = std::min(kRoiTargetBoxPx / near.width, options_.max_detect_upscale);
        dets = DetectFaces(st.detector, gray, roi, scale, options_.detection_threshold);
      }
      if (dets.empty()) {
        // Nothing near the track (or no track): the whole frame.
        const cv::Rect whole(0, 0, gray.cols, gray.rows);
        dets = DetectFaces(st.detector, gray, whole, full_scale, options_.detection_threshold);
        const double fallback_scale =
            std::min(options_.fallback_detect_long_side_px / long_side, options_.max_detect_upscale);
        if (dets.empty() && !have && fallback_scale > full_scale * 1.2 &&
            (st.frames_since_fallback >= options_.redetect_every_frames || had_track)) {
          dets = DetectFaces(st.detector, gray, whole, fallback_scale, options_.detection_threshold);
          st.frames_since_fallback = 0;
        }
      }
      st.frames_since_detect = 0;
      // Choose the subject among detections.
      int pick = -1;
      const cv::Rect2d ref = have ? box : (st.has_subject ? st.subject_box : cv::Rect2d());
      if (ref.width > 0) {
        double best = kMinSubjectIou;
        for (size_t i = 0; i < dets.size(); ++i) {
          const double iou = Iou(dets[i].box, ref);
          if (iou >= best) {
            best = iou;
            pick = static_cast<int>(i);
          }
        }
      }
      if (pick < 0 && !have && !dets.empty()) {
        std::sort(dets.begin(), dets.end(),
                  [](const Detection& a, const Detection& b) { return a.box.area() > b.box.area(); });
        if (dets.size() == 1 || dets[0].box.area() >= options_.subject_dominance_ratio * dets[1].box.area()) {
          pick = 0;
        } else {
          out.dropped = DropReason::kMultipleFaces;
          add_note(absl::StrCat(dets.size(), " faces of similar size, none clearly the subject"));
          st.has_track = false;
          return out;
        }
      }
      if (pick >= 0) {
        box = dets[pick].box;
        lm = PredictLandmarks(model.predictor, gray, box);
        have = true;
        out.tracked = false;
      } else if (have) {
        // Periodic re-detection found nothing near a track that still looks fine (e.g. a
        // yaw beyond the frontal HOG detector's range): keep the tracked landmarks; the
        // pose-residual check below still guards them.
        out.tracked = true;
      }
    } else {
      out.tracked = true;
    }
    if (!have) {
      out.dropped = DropReason::kNoFace;
      st.has_track = false;
      return out;
    }
    out.has_landmarks = true;
    out.landmarks = lm;
    out.face_box = box;
    absl::StatusOr<FaceFeatures> features = ComputeFeatures(bgr, lm, template_);
    if (!features.ok()) {
      out.has_landmarks = false;
      out.dropped = DropReason::kLandmarksUnstable;
      add_note(std::string(features.status().message()));
      st.has_track = false;
      return out;
    }
    out.features = *std::move(features);
    absl::StatusOr<AlignedCrop> sharp_crop =
        MakeAlignedCrop(gray, lm, template_, CropOptions{kSharpnessCropPx, 1.5});
    if (sharp_crop.ok()) out.sharpness = LaplacianVariance(sharp_crop->image);
    if (options_.crop_size_px > 0) {
      absl::StatusOr<AlignedCrop> crop =
          MakeAlignedCrop(bgr, lm, template_, CropOptions{options_.crop_size_px, 1.5});
      if (crop.ok()) out.crop = *std::move(crop);
    }
    // Update the track before the quality checks: a small or blurred face is still the
    // subject; an implausible landmark set is not.
    st.has_track = true;
    st.track_landmarks = lm;
    st.track_box = BoxFromLandmarks(lm);
    st.has_subject = true;
    st.subject_box = st.track_box;
    if (out.features.pose_rms_residual > options_.max_pose_residual_mm) {
      out.dropped = DropReason::kLandmarksUnstable;
      add_note(absl::StrCat("pose fit residual ", out.features.pose_rms_residual, " mm > ",
                            options_.max_pose_residual_mm, " mm"));
      st.has_track = false;
    } else if (std::min(box.width, box.height) < options_.min_face_px) {
      out.dropped = DropReason::kFaceTooSmall;
      add_note(absl::StrCat("face ", static_cast<int>(box.width), " px < ", options_.min_face_px, " px"));
    } else if (out.sharpness < options_.min_sharpness) {
      out.dropped = DropReason::kTooBlurred;
      add_note(absl::StrCat("sharpness ", out.sharpness, " < ", options_.min_sharpness));
    } else {
      out.dropped = DropReason::kNone;
    }
  } catch (const std::exception& e) {
    st.has_track = false;
    return absl::InternalError(absl::StrCat("frame ", frame_index, ": dlib/OpenCV: ", e.what()));
  }
  return out;
}

}  // namespace avatar::face

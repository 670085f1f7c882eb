// Marker calibration of the head a TrackMotion job animates (fit/marker_calibration.h): the
// avatar's own mesh and texture rendered at random KNOWN pose and weights, dlib run on each
// render, and the per-landmark offsets fitted to its detections. A captured texture paints
// the subject's lips and eyes a few millimetres off the template's markers, and the landmark
// solver otherwise absorbs that by bending pose and weights (docs/PERFORMANCE.md).
#ifndef AVATAR_SERVICES_MOTION_HEAD_CALIBRATION_H_
#define AVATAR_SERVICES_MOTION_HEAD_CALIBRATION_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/face/face_analyzer.h"
#include "common/face/face_template.h"
#include "common/fit/marker_calibration.h"
#include "common/head/head_mesh.h"
#include "common/motion/performance.h"
#include "common/motion/random_rig_set.h"
#include "common/render/render_mesh.h"
#include "common/render/renderer.h"
#include "common/rig/rig.h"
#include "common/util/cancel.h"

namespace avatar {

struct HeadCalibrationOptions {
  int renders = 150;  // 0: no calibration
  uint64_t seed = 1;
  // Poses and weights: the §7 sampler (motion::RandomRigSetOptions) with |yaw| <= this
  // (sigma half of it: dlib's detector is frontal), jawOpen redrawn uniform in [0, 1] on
  // jaw_open_fraction of the renders (the sampler opens the jaw rarely).
  double yaw_max_deg = 40;
  double jaw_open_fraction = 0.5;
  // Render size and lens: the landmark solver's default lens (fit::RigidFitOptions) at 0.6 m.
  int width = 640;
  int height = 480;
  fit::MarkerCalibrationOptions fit;
  absl::Status Validate() const;
};

// A random rig sample (the §7 sampler) as a frame: its pose and weights, the head 0.6 m in
// front of the lens.
motion::FrameSolve FrameOfSample(const motion::RigSample& sample);

// `count` frames of the §7 sampler (motion::RandomRigSetOptions, |yaw| <= yaw_max_deg with
// sigma half of it) at FrameOfSample's distance, jawOpen redrawn uniform in [0, 1] on
// jaw_open_fraction of them; time_s = i / 25. Same seed, same frames.
absl::StatusOr<std::vector<motion::FrameSolve>> RandomKnownFrames(int count, uint64_t seed,
                                                                  double yaw_max_deg,
                                                                  double jaw_open_fraction);

// RandomKnownFrames' yaw_max_deg in (0, 80] and jaw_open_fraction in [0, 1], for the Validate()
// of options that carry them; INVALID_ARGUMENT names them as `owner`.yaw_max_deg etc.
absl::Status ValidateKnownFrameSampler(absl::string_view owner, double yaw_max_deg,
                                       double jaw_open_fraction);

// Lighting and outputs of the textured renders (colour only, flat-ish light on a blue-grey
// background, like the GRID clips); motion_eval's synthetic clips use the same.
render::RenderOptions TexturedHeadRenderOptions();

// The head's textured mesh rendered (TexturedHeadRenderOptions) and dlib run afresh on each
// render (no track): what the detector reports on a head whose parameters are known. The
// marker calibration and the pseudo-labels' landmark model (landmark_label_model.h) both
// see the head this way. Not thread-safe: one per thread.
class TexturedHeadDetector {
 public:
  // `mesh` and `texture` must outlive it. `model`: a loaded shape predictor to share
  // (detectors on several threads need only one); null loads the default. INVALID_ARGUMENT
  // for an invalid texture; the detector model's errors (NOT_FOUND when it is not installed).
  static absl::StatusOr<std::unique_ptr<TexturedHeadDetector>> Create(
      const head::HeadMesh& mesh, const render::Texture& texture,
      std::shared_ptr<const face::FaceModel> model = nullptr);
  const std::shared_ptr<const face::FaceModel>& model() const { return model_; }
  struct Detection {
    face::Landmarks2d landmarks;  // image pixels of the camera
    // The analyzer's aligned crop of the render (as the analyze stage aligns a frame), 64 px.
    face::Similarity2d image_from_crop = face::Similarity2d::Zero();
  };
  // The 68 landmarks on a render of `positions` (the full mesh, e.g. the rig evaluated);
  // nullopt when dlib finds no face.
  absl::StatusOr<std::optional<Detection>> Detect(const Eigen::Matrix3Xf& positions,
                                                  const render::Camera& camera);

 private:
  TexturedHeadDetector() = default;
  const render::Texture* texture_ = nullptr;
  std::shared_ptr<const face::FaceModel> model_;
  face::FaceTemplate template_;
  render::RenderMesh mesh_;
  render::Renderer renderer_;
};

// INVALID_ARGUMENT for bad options, a rig that does not match the mesh or an invalid
// texture; FAILED_PRECONDITION when dlib finds the face in fewer than 10 renders; CANCELLED
// when `cancel` fires (checked every render, ~40 ms).
absl::StatusOr<fit::MarkerCalibration> CalibrateHeadMarkers(
    const head::HeadMesh& mesh, const rig::Rig& rig, const render::Texture& texture,
    const HeadCalibrationOptions& options, fit::MarkerCalibrationReport* report = nullptr,
    const CancelToken* cancel = nullptr);

}  // namespace avatar

#endif  // AVATAR_SERVICES_MOTION_HEAD_CALIBRATION_H_

// Pseudo-labels for the regressor's real frames (METHOD.md §9, stage 3; an addition to the
// paper) from a learned model of the detector: an MLP from the 68 detected landmarks alone
// (regress::Regressor with an empty embedding and landmark_inputs) to the 52 weights,
// trained on textured renders of the head at random known parameters, each seen like the
// clip's frames (its frame size, the landmark solver's lens, the face as large as in the
// clip) and detected by dlib afresh (TexturedHeadDetector).
//
// Why: the landmark solver explains the landmarks with the rig under an L2 prior, and where
// several mouth shapes join a wide-open jaw (lips rolled in, shrugged, puckered) 68 points
// cannot tell them apart; it then reads the jaw 0.1-0.3 low. A model trained on renders
// learns what dlib reports on this face for each expression, and the expected weights
// given what it reports, under the §7 sampler's distribution of expressions
// (docs/PERFORMANCE.md, session 22).
#ifndef AVATAR_SERVICES_MOTION_LANDMARK_LABEL_MODEL_H_
#define AVATAR_SERVICES_MOTION_LANDMARK_LABEL_MODEL_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"
#include "common/regress/regressor.h"
#include "common/render/renderer.h"
#include "common/rig/rig.h"
#include "common/util/cancel.h"

namespace avatar {

struct LandmarkLabelModelOptions {
  int renders = 3000;
  // Not the marker calibration's seed (1) nor the evaluation clips' (motion_eval make-clip
  // --seed=1|2): the sampler with one seed draws the same parameters.
  uint64_t seed = 7919;
  // Poses and expressions: RandomKnownFrames (head_calibration.h), as the calibration.
  double yaw_max_deg = 40;
  double jaw_open_fraction = 0.5;
  // Gaussian noise on the training landmarks, in units of the detector's measured error per
  // landmark (the marker calibration's noise_iod): makes the labels less sensitive to the
  // detector's frame-to-frame noise, at some bias toward the mean. 0: none.
  double input_noise = 0.5;
  int steps = 4000;   // training steps (regress::RegressorOptions::stage1_steps)
  // Models trained on the same renders from different initialisations (seed, seed + 1, ...),
  // their weights averaged.
  int ensemble = 3;
  // Renders in parallel (one detector each), and models trained in parallel (one torch
  // thread each; a single model uses all `threads`); 0: one per core.
  int threads = 0;
  absl::Status Validate() const;
};

struct LandmarkLabelModelReport {
  int renders = 0;
  int detected = 0;         // renders dlib found the face in (the training rows)
  double distance_m = 0;    // head distance that gives the clip's face size
  double render_seconds = 0, training_seconds = 0;
};

// Where the frames are seen from.
struct LabelModelView {
  int width = 640, height = 480;  // the clip's frame size
  double fov_x_deg = 40;          // the landmark solver's lens (fit::RigidFitOptions)
  double face_iod_px = 0;         // the clip's median inter-ocular distance; <= 0: 0.6 m away
};

class LandmarkLabelModel {
 public:
  // `noise_iod`: 68 values (the calibration's) when options.input_noise > 0.
  // INVALID_ARGUMENT for bad options, view, texture or a rig that does not match the mesh;
  // FAILED_PRECONDITION when dlib finds the face in fewer than 100 renders; CANCELLED.
  // `progress(message)` every 100 renders and after each model's training.
  static absl::StatusOr<std::unique_ptr<LandmarkLabelModel>> Train(
      const head::HeadMesh& mesh, const rig::Rig& rig, const render::Texture& texture,
      const LabelModelView& view, const std::vector<double>& noise_iod,
      const LandmarkLabelModelOptions& options, const CancelToken* cancel = nullptr,
      const std::function<void(const std::string&)>& progress = nullptr,
      LandmarkLabelModelReport* report = nullptr);

  // The 52 weights (ARKit order, in [0, 1]) for a frame's detected landmarks in its aligned
  // crop (regress_data.h, CropLandmarks). INVALID_ARGUMENT for non-finite landmarks.
  absl::StatusOr<Eigen::VectorXf> Weights(const regress::NormalizedLandmarks& landmarks) const;
  // The same for many frames at once: one row of 52 weights per entry.
  absl::StatusOr<Eigen::MatrixXf> Weights(
      const std::vector<regress::NormalizedLandmarks>& landmarks) const;

  // The ensemble as bytes (a header, then each member's Regressor::ToBytes), and back;
  // INVALID_ARGUMENT for bytes that are not a label model.
  absl::StatusOr<std::string> ToBytes() const;
  static absl::StatusOr<std::unique_ptr<LandmarkLabelModel>> FromBytes(const std::string& bytes,
                                                                       int num_threads = 1);
  // An ensemble of trained members, each a regressor of the landmarks alone (embedding_dim()
  // 0 and reads_landmarks(): LandmarkLabelModelOptions' training, or a bench's); their
  // weights are averaged. INVALID_ARGUMENT for none, more than 16, or any other member.
  static absl::StatusOr<std::unique_ptr<LandmarkLabelModel>> FromMembers(
      std::vector<std::unique_ptr<regress::Regressor>> members);

 private:
  explicit LandmarkLabelModel(std::vector<std::unique_ptr<regress::Regressor>> models)
      : models_(std::move(models)) {}
  std::vector<std::unique_ptr<regress::Regressor>> models_;
};

// `rows` with the label model's 52 weights for each row's landmarks appended as columns:
// the regressor's input when it reads its teacher's answer
// (MotionStageOptions::regressor_reads_label_model). INVALID_ARGUMENT unless there is one
// landmark set per row.
absl::StatusOr<regress::Embeddings> WithLabelModelWeights(
    const LandmarkLabelModel& model, const regress::Embeddings& rows,
    const std::vector<regress::NormalizedLandmarks>& landmarks);

// Moves each prediction's 52 weights toward the label model's for the same frame:
// w <- (1 - fraction) w + fraction t, t the last 52 columns of the prediction's row of
// `rows` as WithLabelModelWeights appended them (MotionStageOptions::label_model_blend).
// INVALID_ARGUMENT unless fraction is in [0, 1], there is one prediction per row and the
// rows have the 52 columns.
absl::Status BlendWithLabelModelWeights(const regress::Embeddings& rows, double fraction,
                                        std::vector<regress::Prediction>* predictions);

}  // namespace avatar

#endif  // AVATAR_SERVICES_MOTION_LANDMARK_LABEL_MODEL_H_

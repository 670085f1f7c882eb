// The learned regressor of METHOD.md §9: small MLPs on the "synthetic" embedding
// e = E(D_S(E(I))) predicting head pose P(e), the jaw controls J(e, P), the other
// expression controls W(e, P, J) and the 68 landmarks L(P, J, W), trained in three stages
// (synthetic supervision; landmark model with the delta hinge; fine-tuning on synthetic and
// real frames through the frozen landmark model). Torch-free header (pImpl).
#ifndef AVATAR_COMMON_REGRESS_REGRESSOR_H_
#define AVATAR_COMMON_REGRESS_REGRESSOR_H_

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/util/cancel.h"

namespace avatar::regress {

inline constexpr int kNumLandmarks = 68;
inline constexpr int kNumControls = 52;  // ARKit order (rig/arkit.h)

// Row-major like deepfake::Latents: one embedding per row.
using Embeddings = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// 68 landmarks, (x, y) normalised to [0, 1] by the crop side (x / width, y / height).
using NormalizedLandmarks = Eigen::Matrix<float, kNumLandmarks, 2, Eigen::RowMajor>;

struct RegressorOptions {
  // Hidden layer widths of each MLP (fully connected + leaky ReLU, sigmoid output).
  std::vector<int> pose_hidden = {256, 128};
  std::vector<int> jaw_hidden = {256, 128};
  std::vector<int> expression_hidden = {256, 256};
  std::vector<int> landmark_hidden = {256, 256};
  double leaky_slope = 0.2;
  // J's and W's outputs (the 52 weights) are (1 + 2m) sigmoid(z) - m, trained unclamped and
  // clamped to [0, 1] only in Predict, so 0 and 1 are reached at finite logits. With m = 0
  // (METHOD.md §9's plain sigmoid) a weight whose target is 0 sits where the sigmoid's
  // gradient vanishes (~2 y^2 under the squared loss), so rest weights settle a few hundredths
  // open and noise only lifts them. In [0, 0.5]; pose and landmark outputs stay plain.
  double weight_output_margin = 0.0;
  // Pose outputs are sigmoids mapped linearly onto [-range, range] degrees.
  double pitch_range_deg = 45;
  double yaw_range_deg = 90;
  double roll_range_deg = 45;
  // Steps (minibatches) of each training stage; batch size per set.
  int stage1_steps = 3000;
  int stage2_steps = 2000;
  int stage3_steps = 2000;
  int batch_size = 64;
  double learning_rate = 1e-3;
  // Stage 3 fine-tunes P, J, W at this fraction of learning_rate (measured on the toy problem
  // of README.md: 0.3 keeps the large-yaw gain of stage 3 and most of the expression accuracy
  // that 1.0 loses).
  double stage3_learning_rate_scale = 0.3;
  // Hinge of stages 2 and 3: landmark errors (Euclidean, normalised units) under delta cost 0.
  double landmark_delta = 0.01;
  // Stage 3: weight of the real-set hinge term relative to the synthetic terms.
  double real_landmark_weight = 1.0;
  // Stage 3: weight of the supervised terms L_P, L_J, L_W (the predicted-conditioning path)
  // on the real frames that carry a pseudo-label (RealExample::labelled, another solver's
  // answer for the frame), relative to the synthetic terms. 0: off (METHOD.md §9 has only
  // the landmark hinge on real frames).
  double real_label_weight = 0.0;
  // Standardise the real embeddings by the real training set's own per-dimension mean, and
  // by the larger of its deviation and the synthetic set's, instead of the synthetic set's
  // statistics (moment alignment of the two domains, like AdaBN, that never magnifies a
  // clip's small spread); Predict(..., Domain::kReal) then uses the same statistics. Needs
  // >= 2 real examples (else the synthetic statistics serve both). Off: METHOD.md §9 has
  // one embedding space.
  bool standardize_real_separately = false;
  // The last this many embedding columns are in the same units on both domains (another
  // model's estimate from the landmarks, say): with standardize_real_separately the real
  // rows keep the synthetic statistics on them, as on the landmark columns. At most the
  // embedding's width (Train: INVALID_ARGUMENT). Training only; the statistics are stored.
  int shared_statistics_columns = 0;
  // The shared_statistics_columns as a function of a row's landmarks (another model's
  // estimate from them, e.g. a label model's 52 weights): one row of that many values per
  // landmark set. With landmark_inputs, each training batch whose landmark columns get
  // noise (landmark_input_noise_iod, real_landmark_input_noise_scale) has those columns
  // recomputed from its noised landmarks, so they carry the detector's noise as the landmark
  // columns do; computed once from the exact landmarks they are exact where the landmark
  // columns are not, and the MLPs learn to follow them, detector noise and all. Empty: the
  // columns as given. Needs landmark_inputs and shared_statistics_columns > 0 (Validate).
  // Training only (not stored); called from the training thread.
  std::function<absl::StatusOr<Eigen::MatrixXf>(const std::vector<NormalizedLandmarks>&)>
      shared_columns_of_landmarks;
  // Each MLP input row is the embedding followed by the frame's 68 normalised landmarks
  // (136 columns: x0, y0, x1, ...): SyntheticExample::landmarks on synthetic rows, the
  // detector's RealExample::landmarks on real rows, and the detector's landmarks passed to
  // Predict. The landmark columns keep the synthetic set's statistics on real rows even with
  // standardize_real_separately (the clip's own mean would subtract its average expression).
  // Off: METHOD.md §9, whose regressor reads the embedding alone.
  bool landmark_inputs = false;
  // With landmark_inputs: the detector's error per landmark (RMS Euclidean distance, as a
  // fraction of the inter-ocular distance; 68 entries, e.g. fit::MarkerCalibration::noise_iod),
  // added as fresh Gaussian noise to the synthetic rows' landmark columns in each batch of
  // stages 1 and 3, so P, J and W trust each landmark as far as the real rows' detector
  // landmarks deserve. Empty: the synthetic rows keep their exact landmarks. Training only
  // (not stored with the model).
  std::vector<double> landmark_input_noise_iod;
  // Stage 3 adds this many times that noise to the real rows' landmark columns too (their
  // labels unchanged), so that the detector's frame-to-frame noise is not read as motion:
  // pseudo-labels from a landmark fit follow that noise, and fitting them alone teaches the
  // MLPs to follow it as well. 0, or without landmark_input_noise_iod: the real rows keep
  // their landmarks.
  double real_landmark_input_noise_scale = 0;
  // Stage 3 generalisation to the clip's frames it has no label for (held-out frames, frames
  // whose fit failed). The real rows are few (a clip's frames) and weigh much, so stage 3
  // can learn each frame by heart; these two put other training points around them. Both
  // off by default: on two synthetic avatar clips (motion_rerun, docs/PERFORMANCE.md,
  // session 24) each lowered the held-out frames' jawOpen error on one clip (0.077 ->
  // 0.058-0.061) but raised it on the other, whose pseudo-labels were good enough that
  // learning them by heart was the better answer (all frames 0.041 -> 0.049).
  // Gaussian noise of this deviation, in standardised units, on the real rows' embedding
  // columns (not the landmark columns, which have their own noise above, nor the
  // shared_statistics_columns). 0: none.
  double real_embedding_noise = 0;
  // This fraction of each stage-3 real batch is made of interpolations between two labelled
  // neighbouring frames at most real_interpolation_max_gap frames apart (RealExample::frame):
  // embedding, landmarks and pseudo-label all blended by one uniform factor, as a frame
  // between the two would read (METHOD.md §7.2 interpolates synthetic samples the same
  // way). 0: none; in [0, 1].
  double real_interpolation_fraction = 0;
  int real_interpolation_max_gap = 2;  // >= 1
  uint64_t seed = 1;
  int num_threads = 0;  // torch intra-op threads; 0 = all cores
  absl::Status Validate() const;
};

// A synthetic sample: its embedding and the ground truth it was rendered with. Pose in the
// performance convention (motion/performance.h), seen from the aligned crop's camera.
struct SyntheticExample {
  double pitch_deg = 0, yaw_deg = 0, roll_deg = 0;
  Eigen::VectorXf weights;         // kNumControls, in [0, 1]
  NormalizedLandmarks landmarks;   // m for this sample (projected rig landmarks in the crop)
};

// A real frame: its embedding and the detector's landmarks in the aligned crop; optionally
// a pseudo-label, another solver's pose and weights for the frame (same conventions as
// SyntheticExample), which stage 3 fits with RegressorOptions::real_label_weight.
struct RealExample {
  NormalizedLandmarks landmarks;
  // The frame's time index, with which stage 3 finds neighbouring frames
  // (RegressorOptions::real_interpolation_fraction): two consecutive examples of `real`
  // whose indices rise by 1 to real_interpolation_max_gap are neighbours, so number each
  // clip's frames in order and keep clips apart by more than the gap. -1: unknown (never
  // interpolated).
  int frame = -1;
  bool labelled = false;
  double pitch_deg = 0, yaw_deg = 0, roll_deg = 0;  // when labelled
  Eigen::VectorXf weights;                           // when labelled: kNumControls, in [0, 1]
};

struct Prediction {
  double pitch_deg = 0, yaw_deg = 0, roll_deg = 0;
  Eigen::VectorXf weights;        // kNumControls, in [0, 1]
  NormalizedLandmarks landmarks;  // L(P(e), J(e, P), W(e, P, J))
};

// Mean loss terms at the end of each stage (on the training data), for reports and tests.
struct TrainingReport {
  double stage1_pose = 0, stage1_jaw = 0, stage1_expression = 0;
  double stage2_landmark_hinge = 0;
  double stage3_pose = 0, stage3_jaw = 0, stage3_expression = 0;
  double stage3_synthetic_hinge = 0, stage3_real_hinge = 0;
  // L_P + L_J + L_W on the labelled real frames (0 without labels or weight).
  double stage3_real_label = 0;
  int real_labelled = 0;  // real examples with a pseudo-label
  // The real rows were standardised by their own statistics
  // (RegressorOptions::standardize_real_separately and >= 2 real examples).
  bool real_standardized_separately = false;
  double seconds = 0;
  // Synthetic samples whose pose was outside +-range on some angle; their pose targets were
  // clamped to the range (the sigmoid outputs cannot represent more).
  int synthetic_poses_clamped = 0;
  // Wall time of each stage (seconds / steps = time per training step).
  double stage1_seconds = 0, stage2_seconds = 0, stage3_seconds = 0;
};

class Regressor {
 public:
  // Trains all three stages. synthetic_embeddings rows match synthetic (>= 2 rows);
  // real_embeddings rows match real (may be empty: stage 3 then uses synthetic only).
  // Same column count (the embedding size) everywhere; 0 columns only with
  // options.landmark_inputs (the landmarks alone). INVALID_ARGUMENT on mismatches or
  // non-finite values (poses outside the ranges are clamped, see TrainingReport);
  // CANCELLED between steps; progress over all stages.
  static absl::StatusOr<std::unique_ptr<Regressor>> Train(
      const Embeddings& synthetic_embeddings, const std::vector<SyntheticExample>& synthetic,
      const Embeddings& real_embeddings, const std::vector<RealExample>& real,
      const RegressorOptions& options, const CancelToken* cancel = nullptr,
      const ProgressFn& progress = {});
  // From ToBytes(); INVALID_ARGUMENT if the bytes are not a regressor.
  static absl::StatusOr<std::unique_ptr<Regressor>> FromBytes(const std::string& bytes,
                                                              int num_threads = 0);
  ~Regressor();

  absl::StatusOr<std::string> ToBytes() const;
  // Columns of the embeddings Train and Predict take (without the landmark columns of
  // RegressorOptions::landmark_inputs, which the regressor appends itself).
  int embedding_dim() const;
  // options().landmark_inputs: Predict needs the frames' landmarks.
  bool reads_landmarks() const;
  const RegressorOptions& options() const;
  const TrainingReport& report() const;  // zeros for a loaded model

  // Which set's statistics standardise the rows (RegressorOptions::standardize_real_separately).
  enum class Domain { kReal, kSynthetic };
  // One prediction per row; INVALID_ARGUMENT on a wrong column count, or, when the regressor
  // reads_landmarks(), unless landmarks has one entry per row (otherwise landmarks is
  // unused and may be empty). Landmarks as RealExample::landmarks. Thread-safe.
  absl::StatusOr<std::vector<Prediction>> Predict(
      const Embeddings& embeddings, const std::vector<NormalizedLandmarks>& landmarks,
      Domain domain = Domain::kReal) const;
  // For a regressor that does not read landmarks.
  absl::StatusOr<std::vector<Prediction>> Predict(const Embeddings& embeddings,
                                                  Domain domain = Domain::kReal) const;

 private:
  struct Impl;
  explicit Regressor(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The jaw controls J predicts (jawForward, jawLeft, jawRight, jawOpen, ARKit indices); W
// predicts the other 48.
const std::array<int, 4>& JawControls();

// Predictions against synthetic labels, in the terms of the motion evaluation (pose error
// per sample (|d pitch| + |d yaw| + |d roll|) / 3; |d jawOpen|; RMS over the 52 weights),
// averaged over samples. On the training samples themselves it is the regressor's fit in the
// domain it learned: what it reads where the segmentation swap is perfect.
struct LabelErrors {
  int samples = 0;
  double pose_mae_deg = 0;
  double jaw_open_mae = 0;
  double weights_rmse = 0;
};
// INVALID_ARGUMENT when the counts differ, there are none, or a weight vector is not 52 long.
absl::StatusOr<LabelErrors> CompareToLabels(const std::vector<Prediction>& predictions,
                                            const std::vector<SyntheticExample>& labels);

}  // namespace avatar::regress

#endif  // AVATAR_COMMON_REGRESS_REGRESSOR_H_

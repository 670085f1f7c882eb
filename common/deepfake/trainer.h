// Trainer of the deepfake network (METHOD.md §3): real crops A and synthetic renders B in,
// checkpoints (weights, Adam states, step, RNG states) and preview PNGs out to an
// ObjectStore. Torch-free header (pimpl) so services can include it cheaply.
#ifndef AVATAR_COMMON_DEEPFAKE_TRAINER_H_
#define AVATAR_COMMON_DEEPFAKE_TRAINER_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/deepfake/options.h"
#include "common/objstore/object_store.h"
#include "common/util/cancel.h"
#include "opencv2/core.hpp"

namespace avatar::deepfake {

// Training images; any size (resized to ModelOptions::resolution), 8-bit BGR, gray or BGRA.
struct TrainingData {
  std::vector<cv::Mat> a;       // I_A: curated real crops
  std::vector<cv::Mat> b;       // I_B: synthetic renders
  std::vector<cv::Mat> mask_a;  // empty, or one 8-bit mask per a (non-zero = face region)
  std::vector<cv::Mat> mask_b;  // empty, or one per b
  // Priority regions (eyes and mouth, face::EyesMouthMask): empty, or one 8-bit map per
  // image (non-zero = priority); their mean L1 is added with LossOptions::priority_weight.
  std::vector<cv::Mat> priority_a;
  std::vector<cv::Mat> priority_b;
};

// Decodes encoded images (PNG/JPEG/... bytes, e.g. object-store values) into TrainingData.
// INVALID_ARGUMENT naming the blob that does not decode.
absl::StatusOr<TrainingData> DecodeTrainingData(const std::vector<std::string>& a_blobs,
                                                const std::vector<std::string>& b_blobs,
                                                const std::vector<std::string>& mask_a_blobs = {},
                                                const std::vector<std::string>& mask_b_blobs = {});

// Loss values of one step. GAN entries are 0 during the warm-up.
struct TrainLosses {
  double recon_a = 0;          // ||D_A(E(I_A)) - I_A|| (weighted L1 [+ DSSIM])
  double recon_b = 0;          // ||D_B(E(I_B)) - I_B||
  double image_gan_gen = 0;    // ||1 - G_image(D_A(E(I_A)))||: what D_A minimises
  double f_image = 0;          // f_image before the G_image update: what G_image minimises
  double latent_gan_enc = 0;   // ||G_latent(E(I_A))|| + ||1 - G_latent(E(I_B))||: E minimises
  double f_latent = 0;         // f_latent before the G_latent update
  double total = 0;            // autoencoder objective actually minimised
};

struct TrainProgress {
  int64_t step = 0;       // steps completed (across resumes)
  int64_t max_steps = 0;
  TrainLosses losses;     // of the last step
  double it_per_s = 0;    // over the last <= 20 steps of this Run()
  double eta_s = 0;       // to the nearer of max_steps and the wall budget
  double elapsed_s = 0;   // of this Run()
};

// Where a run keeps its state. All optional: without a store nothing is written.
struct TrainerStorage {
  ObjectStore* store = nullptr;  // not owned; must outlive the Trainer
  std::string checkpoint_key;    // e.g. "runs/<id>/checkpoint.pt"
  std::string preview_prefix;    // previews go to <prefix>/step_00001000.png; empty = none
};

struct RunCallbacks {
  ProgressFn progress;                                   // fraction + one-line summary
  std::function<void(const TrainProgress&)> on_step;    // after every step
  std::function<void(int64_t step, const std::string& png)> on_preview;
};

class Trainer {
 public:
  // Builds the networks (seeded), converts data to tensors. INVALID_ARGUMENT for bad
  // options or data (empty set, mask count mismatch, undecodable image).
  static absl::StatusOr<std::unique_ptr<Trainer>> Create(const TrainOptions& options,
                                                         const TrainingData& data,
                                                         TrainerStorage storage = {});
  ~Trainer();
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;

  // One optimisation step. With a token, cancellation interrupts the step between layers
  // (forward and backward) and returns CANCELLED with the state as before the step.
  absl::StatusOr<TrainLosses> Step(const CancelToken* cancel = nullptr);

  // Steps until max_steps (total) or the wall budget; checkpoints every checkpoint_every
  // steps, at the end and on cancel; previews every preview_every steps. Returns the final
  // progress, or CANCELLED (after writing the checkpoint) when cancel fires.
  absl::StatusOr<TrainProgress> Run(const CancelToken* cancel, const RunCallbacks& cb = {});

  // Full training state (weights, optimiser states, step, RNG states, options) as bytes.
  absl::StatusOr<std::string> SaveCheckpoint() const;
  // Continues a run from SaveCheckpoint bytes. The model options must match.
  absl::Status RestoreCheckpoint(const std::string& bytes);
  // Writes SaveCheckpoint() to storage.checkpoint_key (FAILED_PRECONDITION without one).
  absl::Status WriteCheckpoint();
  // Restores from storage.checkpoint_key if it exists: true if restored, false if absent.
  absl::StatusOr<bool> ResumeFromStore();

  // Weights and model options only (what DeepfakeModel::FromBytes loads).
  absl::StatusOr<std::string> ExportModel() const;
  // PNG with rows A, D_A(E(A)), B, D_B(E(B)), D_A(E(B)), D_B(E(A)) of the first
  // preview_count samples (unaugmented).
  absl::StatusOr<std::string> RenderPreviewPng() const;

  int64_t step() const;
  const TrainOptions& options() const;

 private:
  struct Impl;
  explicit Trainer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Reads a whole object (used for checkpoints and models); NOT_FOUND if missing.
absl::StatusOr<std::string> ReadObject(ObjectStore& store, absl::string_view key);
// Writes data under key in 4 MiB appends and commits atomically.
absl::Status WriteObject(ObjectStore& store, absl::string_view key, absl::string_view data);

}  // namespace avatar::deepfake

#endif  // AVATAR_COMMON_DEEPFAKE_TRAINER_H_

// Inference with a trained deepfake network: batch encode to latents, decode with D_A or
// D_B, and swap (D_A(E(I_B)) turns a render into a real-looking frame, D_B(E(I_A)) a real
// frame into the synthetic domain, e.g. a segmentation image). Torch-free header.
#ifndef AVATAR_COMMON_DEEPFAKE_MODEL_H_
#define AVATAR_COMMON_DEEPFAKE_MODEL_H_

#include <memory>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/deepfake/options.h"
#include "common/objstore/object_store.h"
#include "opencv2/core.hpp"

namespace avatar::deepfake {

// Latent codes, one row per image (latent_dim columns).
using Latents = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

class DeepfakeModel {
 public:
  // From Trainer::ExportModel() or Trainer::SaveCheckpoint() bytes (optimiser state is
  // ignored). INVALID_ARGUMENT if the bytes are not a deepfake model. num_threads 0 = all.
  static absl::StatusOr<std::unique_ptr<DeepfakeModel>> FromBytes(const std::string& bytes,
                                                                  int num_threads = 0);
  // Reads the object at key first; NOT_FOUND if missing.
  static absl::StatusOr<std::unique_ptr<DeepfakeModel>> Load(ObjectStore& store,
                                                             absl::string_view key,
                                                             int num_threads = 0);
  ~DeepfakeModel();

  const ModelOptions& options() const;

  // Images: 8-bit BGR/gray/BGRA or float BGR in [0,1], any size (resized to the model's
  // resolution). Outputs are 8-bit BGR at the model's resolution. Work is split into
  // batches of batch_size. Safe to call from several threads at once.
  absl::StatusOr<Latents> Encode(const std::vector<cv::Mat>& images, int batch_size = 32) const;
  absl::StatusOr<std::vector<cv::Mat>> DecodeA(const Latents& latents, int batch_size = 32) const;
  absl::StatusOr<std::vector<cv::Mat>> DecodeB(const Latents& latents, int batch_size = 32) const;
  // D_A(E(images)): B-domain images (renders) into the A domain (real).
  absl::StatusOr<std::vector<cv::Mat>> SwapToA(const std::vector<cv::Mat>& images,
                                               int batch_size = 32) const;
  // D_B(E(images)): A-domain images (real) into the B domain (synthetic).
  absl::StatusOr<std::vector<cv::Mat>> SwapToB(const std::vector<cv::Mat>& images,
                                               int batch_size = 32) const;

 private:
  struct Impl;
  explicit DeepfakeModel(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace avatar::deepfake

#endif  // AVATAR_COMMON_DEEPFAKE_MODEL_H_

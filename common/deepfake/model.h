// Inference with a trained deepfake network: batch encode to latents, decode with D_A or
// D_B, and swap (D_A(E(I_B)) turns a render into a real-looking frame, D_B(E(I_A)) a real
// frame into the synthetic domain, e.g. a segmentation image). Torch-free header.
#ifndef AVATAR_COMMON_DEEPFAKE_MODEL_H_
#define AVATAR_COMMON_DEEPFAKE_MODEL_H_

#include <functional>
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

class QuantizedNetworks;  // quantized.h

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

  // An int8 copy of this model (quantized.h): the same interface, with D_A's and D_B's
  // (and, with Int8Options::quantize_encoder, E's) convolutions in int8 through libtorch's
  // oneDNN engine, their activation ranges calibrated on `calibration` (images like those
  // it will be given, any size; e.g. the frames of the clip), except the wide 3x3 ones,
  // which run in float through a Winograd kernel (Int8Options::winograd_min_channels). The two models share the float weights; this one is unchanged.
  // FAILED_PRECONDITION where libtorch has no oneDNN quantised engine.
  absl::StatusOr<std::unique_ptr<DeepfakeModel>> Int8(const std::vector<cv::Mat>& calibration,
                                                      const Int8Options& options = {}) const;
  // The int8 copy's calibration (activation ranges, options) as JSON, and the same int8
  // model rebuilt from it, in another process (the regress stage stores it so the solve
  // stage runs the regressor on the embeddings it was trained on). Int8Calibration:
  // FAILED_PRECONDITION on a float model; Int8FromCalibration: INVALID_ARGUMENT if the text
  // is not a calibration of this architecture.
  absl::StatusOr<std::string> Int8Calibration() const;
  absl::StatusOr<std::unique_ptr<DeepfakeModel>> Int8FromCalibration(
      const std::string& calibration) const;
  bool is_int8() const;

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
  // A copy sharing the float weights, with the int8 networks `make` builds.
  absl::StatusOr<std::unique_ptr<DeepfakeModel>> WithInt8(
      const std::function<absl::StatusOr<std::unique_ptr<QuantizedNetworks>>()>& make)
      const;
  std::unique_ptr<Impl> impl_;
};

}  // namespace avatar::deepfake

#endif  // AVATAR_COMMON_DEEPFAKE_MODEL_H_

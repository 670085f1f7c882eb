#include "common/deepfake/model.h"

#include "absl/strings/str_cat.h"
#include "common/deepfake/networks.h"
#include "common/deepfake/ops.h"
#include "common/deepfake/quantized.h"
#include "common/deepfake/trainer.h"
#include "common/util/status_macros.h"

namespace avatar::deepfake {

struct DeepfakeModel::Impl {
  explicit Impl(const ModelOptions& m) : nets(m) {}
  // Shares `shared`'s modules (the int8 copy).
  explicit Impl(const Networks& shared) : nets(shared) {}
  Networks nets;
  int num_threads = 0;
  std::unique_ptr<const QuantizedNetworks> int8;  // set on an int8 copy

  torch::Tensor RunDecoder(bool to_a, const torch::Tensor& z) {
    if (int8 != nullptr) return int8->Decode(to_a, z);
    return (to_a ? nets.decoder_a : nets.decoder_b)->forward(z);
  }

  absl::StatusOr<std::vector<cv::Mat>> Decode(bool to_a, const Latents& z, int batch) {
    if (z.cols() != nets.options.latent_dim) {
      return absl::InvalidArgumentError(absl::StrCat("latents have ", z.cols(),
                                                     " columns, the model's latent_dim is ",
                                                     nets.options.latent_dim));
    }
    std::vector<cv::Mat> out;
    RETURN_IF_ERROR(TorchCall("deepfake decode", [&] {
      SetTorchThreads(num_threads);
      torch::NoGradGuard no_grad;
      for (int64_t i = 0; i < z.rows(); i += batch) {
        const int64_t n = std::min<int64_t>(batch, z.rows() - i);
        const torch::Tensor t =
            torch::from_blob(const_cast<float*>(z.data() + i * z.cols()), {n, z.cols()},
                             torch::kFloat);
        for (cv::Mat& m : TensorToImages(RunDecoder(to_a, t))) out.push_back(m);
      }
    }));
    return out;
  }

  // E(images[begin, end)) as a [n, latent_dim] tensor; the caller holds a NoGradGuard.
  absl::StatusOr<torch::Tensor> EncodeBatch(const std::vector<cv::Mat>& images, size_t begin,
                                            size_t end) {
    const std::vector<cv::Mat> chunk(images.begin() + begin, images.begin() + end);
    ASSIGN_OR_RETURN(torch::Tensor u8, ImagesToTensor(chunk, nets.options.resolution, "image"));
    torch::Tensor z;
    RETURN_IF_ERROR(TorchCall("deepfake encode", [&] {
      const torch::Tensor x = u8.to(torch::kFloat).div_(255);
      z = int8 != nullptr ? int8->Encode(x) : EncodeForInference(*nets.encoder, x);
    }));
    return z;
  }

  absl::StatusOr<std::vector<cv::Mat>> Swap(bool to_a, const std::vector<cv::Mat>& images,
                                            int batch) {
    if (batch < 1) return absl::InvalidArgumentError("batch_size must be >= 1");
    SetTorchThreads(num_threads);
    torch::NoGradGuard no_grad;
    std::vector<cv::Mat> out;
    for (size_t i = 0; i < images.size(); i += batch) {
      ASSIGN_OR_RETURN(torch::Tensor z,
                       EncodeBatch(images, i, std::min(images.size(), i + batch)));
      RETURN_IF_ERROR(TorchCall("deepfake decode", [&] {
        for (cv::Mat& m : TensorToImages(RunDecoder(to_a, z))) {
          out.push_back(m);
        }
      }));
    }
    return out;
  }
};

DeepfakeModel::DeepfakeModel(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DeepfakeModel::~DeepfakeModel() = default;

absl::StatusOr<std::unique_ptr<DeepfakeModel>> DeepfakeModel::FromBytes(const std::string& bytes,
                                                                        int num_threads) {
  torch::serialize::InputArchive ar;
  try {
    ArchiveFromBytes(bytes, ar);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(
        "deepfake model (", bytes.size(), " bytes) is not a torch archive: ", e.what()));
  }
  ASSIGN_OR_RETURN(ModelOptions options, ReadModelOptions(ar));
  std::unique_ptr<Impl> impl;
  RETURN_IF_ERROR(TorchCall("loading the deepfake model", [&] {
    SetTorchThreads(num_threads);
    impl = std::make_unique<Impl>(options);
    LoadNetworkWeights(ar, impl->nets);
    impl->nets.encoder->eval();
  }));
  impl->num_threads = num_threads;
  return std::unique_ptr<DeepfakeModel>(new DeepfakeModel(std::move(impl)));
}

absl::StatusOr<std::unique_ptr<DeepfakeModel>> DeepfakeModel::Load(ObjectStore& store,
                                                                   absl::string_view key,
                                                                   int num_threads) {
  absl::StatusOr<std::string> bytes = ReadObject(store, key);
  if (!bytes.ok()) return Annotate(bytes.status(), absl::StrCat("loading deepfake model ", key));
  absl::StatusOr<std::unique_ptr<DeepfakeModel>> model = FromBytes(*bytes, num_threads);
  if (!model.ok()) return Annotate(model.status(), absl::StrCat("deepfake model ", key));
  return model;
}

const ModelOptions& DeepfakeModel::options() const { return impl_->nets.options; }

bool DeepfakeModel::is_int8() const { return impl_->int8 != nullptr; }

absl::StatusOr<std::string> DeepfakeModel::Int8Calibration() const {
  if (!is_int8()) return absl::FailedPreconditionError("the model is not int8");
  return impl_->int8->Calibration();
}

absl::StatusOr<std::unique_ptr<DeepfakeModel>> DeepfakeModel::Int8FromCalibration(
    const std::string& calibration) const {
  return WithInt8([&] { return QuantizedNetworks::FromCalibration(impl_->nets, calibration); });
}

absl::StatusOr<std::unique_ptr<DeepfakeModel>> DeepfakeModel::WithInt8(
    const std::function<absl::StatusOr<std::unique_ptr<QuantizedNetworks>>()>& make) const {
  if (is_int8()) return absl::FailedPreconditionError("the model is already int8");
  auto impl = std::make_unique<Impl>(impl_->nets);
  impl->num_threads = impl_->num_threads;
  absl::StatusOr<std::unique_ptr<QuantizedNetworks>> q;
  RETURN_IF_ERROR(TorchCall("int8 calibration", [&] {
    SetTorchThreads(impl_->num_threads);
    q = make();
  }));
  if (!q.ok()) return q.status();
  impl->int8 = *std::move(q);
  return std::unique_ptr<DeepfakeModel>(new DeepfakeModel(std::move(impl)));
}

absl::StatusOr<std::unique_ptr<DeepfakeModel>> DeepfakeModel::Int8(
    const std::vector<cv::Mat>& calibration, const Int8Options& options) const {
  if (calibration.empty()) {
    return absl::InvalidArgumentError("int8 calibration needs at least one image");
  }
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(torch::Tensor u8, ImagesToTensor(calibration, impl_->nets.options.resolution,
                                                    "calibration image"));
  return WithInt8([&] {
    return QuantizedNetworks::Calibrate(impl_->nets, u8.to(torch::kFloat).div_(255), options);
  });
}

absl::StatusOr<Latents> DeepfakeModel::Encode(const std::vector<cv::Mat>& images,
                                              int batch_size) const {
  if (batch_size < 1) return absl::InvalidArgumentError("batch_size must be >= 1");
  SetTorchThreads(impl_->num_threads);
  torch::NoGradGuard no_grad;
  Latents out(static_cast<Eigen::Index>(images.size()), impl_->nets.options.latent_dim);
  for (size_t i = 0; i < images.size(); i += batch_size) {
    const size_t end = std::min(images.size(), i + batch_size);
    ASSIGN_OR_RETURN(torch::Tensor z, impl_->EncodeBatch(images, i, end));
    z = z.contiguous();
    std::copy(z.data_ptr<float>(), z.data_ptr<float>() + z.numel(),
              out.data() + i * out.cols());
  }
  return out;
}

absl::StatusOr<std::vector<cv::Mat>> DeepfakeModel::DecodeA(const Latents& latents,
                                                            int batch_size) const {
  if (batch_size < 1) return absl::InvalidArgumentError("batch_size must be >= 1");
  return impl_->Decode(true, latents, batch_size);
}

absl::StatusOr<std::vector<cv::Mat>> DeepfakeModel::DecodeB(const Latents& latents,
                                                            int batch_size) const {
  if (batch_size < 1) return absl::InvalidArgumentError("batch_size must be >= 1");
  return impl_->Decode(false, latents, batch_size);
}

absl::StatusOr<std::vector<cv::Mat>> DeepfakeModel::SwapToA(const std::vector<cv::Mat>& images,
                                                            int batch_size) const {
  return impl_->Swap(true, images, batch_size);
}

absl::StatusOr<std::vector<cv::Mat>> DeepfakeModel::SwapToB(const std::vector<cv::Mat>& images,
                                                            int batch_size) const {
  return impl_->Swap(false, images, batch_size);
}

}  // namespace avatar::deepfake

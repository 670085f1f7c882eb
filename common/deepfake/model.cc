#include "common/deepfake/model.h"

#include "absl/strings/str_cat.h"
#include "common/deepfake/networks.h"
#include "common/deepfake/ops.h"
#include "common/deepfake/trainer.h"
#include "common/util/status_macros.h"

namespace avatar::deepfake {

struct DeepfakeModel::Impl {
  explicit Impl(const ModelOptions& m) : nets(m) {}
  Networks nets;
  int num_threads = 0;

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
      Decoder& dec = to_a ? nets.decoder_a : nets.decoder_b;
      for (int64_t i = 0; i < z.rows(); i += batch) {
        const int64_t n = std::min<int64_t>(batch, z.rows() - i);
        const torch::Tensor t =
            torch::from_blob(const_cast<float*>(z.data() + i * z.cols()), {n, z.cols()},
                             torch::kFloat);
        for (cv::Mat& m : TensorToImages(dec->forward(t))) out.push_back(m);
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
      z = nets.encoder->forward(u8.to(torch::kFloat).div_(255));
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
        for (cv::Mat& m : TensorToImages((to_a ? nets.decoder_a : nets.decoder_b)->forward(z))) {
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

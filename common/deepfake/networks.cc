#include "common/deepfake/networks.h"

#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"

namespace avatar::deepfake {
namespace F = torch::nn::functional;
namespace {

torch::nn::Conv2d Conv(int c_in, int c_out, int k, int stride, int pad) {
  return torch::nn::Conv2d(
      torch::nn::Conv2dOptions(c_in, c_out, k).stride(stride).padding(pad));
}

torch::Tensor Lrelu(const torch::Tensor& x, double slope) {
  return torch::leaky_relu(x, slope);
}

constexpr const char* kOptionKeys[] = {
    "model/resolution",     "model/latent_dim",         "model/encoder_width",
    "model/decoder_width",  "model/max_channels",       "model/bottleneck_max",
    "model/decoder_res_blocks", "model/image_disc_width", "model/latent_disc_hidden"};

std::vector<int64_t> OptionValues(const ModelOptions& m) {
  return {m.resolution,    m.latent_dim,     m.encoder_width,
          m.decoder_width, m.max_channels,   m.bottleneck_max,
          m.decoder_res_blocks ? 1 : 0, m.image_disc_width, m.latent_disc_hidden};
}

}  // namespace

void Interrupter::Point(const torch::Tensor& x) const {
  if (token_ == nullptr) return;
  if (token_->cancelled()) throw StepInterrupted();
  if (x.requires_grad()) {
    const CancelToken* token = token_;
    x.register_hook([token](const torch::Tensor&) {
      if (token->cancelled()) throw StepInterrupted();
    });
  }
}

EncoderImpl::EncoderImpl(const ModelOptions& m) {
  int c_in = 3;
  for (int i = 0; i < m.Stages(); ++i) {
    const int c = std::min(m.encoder_width << i, m.max_channels);
    convs_.push_back(register_module(absl::StrCat("conv", i), Conv(c_in, c, 5, 2, 2)));
    c_in = c;
  }
  const int b = m.BottleneckSide();
  fc_ = register_module("fc", torch::nn::Linear(c_in * b * b, m.latent_dim));
}

torch::Tensor EncoderImpl::forward(torch::Tensor x, const Interrupter& stop) {
  for (auto& conv : convs_) {
    x = Lrelu(conv->forward(x), kEncoderSlope);
    stop.Point(x);
  }
  return fc_->forward(x.flatten(1));
}

ResBlockImpl::ResBlockImpl(int c) {
  c1_ = register_module("c1", Conv(c, c, 3, 1, 1));
  c2_ = register_module("c2", Conv(c, c, 3, 1, 1));
}

torch::Tensor ResBlockImpl::forward(torch::Tensor x) {
  torch::Tensor y = c2_->forward(Lrelu(c1_->forward(x), kResBlockSlope));
  return Lrelu(x + y, kResBlockSlope);
}

DecoderImpl::DecoderImpl(const ModelOptions& m) {
  const int n = m.Stages();
  side0_ = m.BottleneckSide();
  c0_ = std::min(m.decoder_width << n, m.max_channels);
  fc_ = register_module("fc", torch::nn::Linear(m.latent_dim, c0_ * side0_ * side0_));
  int c_in = c0_;
  for (int j = 0; j < n; ++j) {
    const int c = std::min(m.decoder_width << (n - 1 - j), m.max_channels);
    ups_.push_back(register_module(absl::StrCat("up", j), Conv(c_in, 4 * c, 3, 1, 1)));
    if (m.decoder_res_blocks) {
      res_.push_back(register_module(absl::StrCat("res", j), ResBlock(c)));
    }
    c_in = c;
  }
  out_ = register_module("out", Conv(c_in, 3, 1, 1, 0));
}

torch::Tensor DecoderImpl::forward(torch::Tensor z, const Interrupter& stop) {
  torch::Tensor x = fc_->forward(z).view({-1, c0_, side0_, side0_});
  for (size_t j = 0; j < ups_.size(); ++j) {
    x = torch::pixel_shuffle(Lrelu(ups_[j]->forward(x), kUpscaleSlope), 2);
    stop.Point(x);
    if (!res_.empty()) {
      x = res_[j]->forward(x);
      stop.Point(x);
    }
  }
  // Linear output around mid-grey; consumers clamp to [0, 1] (see networks.h for why).
  return out_->forward(x) + kDecoderOffset;
}

ImageDiscImpl::ImageDiscImpl(const ModelOptions& m) {
  const int w = m.image_disc_width;
  c1_ = register_module("c1", Conv(3, w, 4, 2, 1));
  c2_ = register_module("c2", Conv(w, 2 * w, 4, 2, 1));
  c3_ = register_module("c3", Conv(2 * w, 4 * w, 4, 2, 1));
  c4_ = register_module("c4", Conv(4 * w, 1, 3, 1, 1));
}

torch::Tensor ImageDiscImpl::forward(torch::Tensor x) {
  x = Lrelu(c1_->forward(x), 0.2);
  x = Lrelu(c2_->forward(x), 0.2);
  x = Lrelu(c3_->forward(x), 0.2);
  return torch::sigmoid(c4_->forward(x));
}

LatentDiscImpl::LatentDiscImpl(const ModelOptions& m) {
  const int h = m.latent_disc_hidden;
  l1_ = register_module("l1", torch::nn::Linear(m.latent_dim, h));
  l2_ = register_module("l2", torch::nn::Linear(h, h));
  l3_ = register_module("l3", torch::nn::Linear(h, 1));
}

torch::Tensor LatentDiscImpl::forward(torch::Tensor z) {
  z = Lrelu(l1_->forward(z), 0.2);
  z = Lrelu(l2_->forward(z), 0.2);
  return torch::sigmoid(l3_->forward(z));
}

Networks::Networks(const ModelOptions& m)
    : options(m),
      encoder(m),
      decoder_a(m),
      decoder_b(m),
      image_disc(m),
      latent_disc(m) {}

std::vector<torch::Tensor> Networks::AutoencoderParameters() const {
  std::vector<torch::Tensor> p = encoder->parameters();
  for (const auto& t : decoder_a->parameters()) p.push_back(t);
  for (const auto& t : decoder_b->parameters()) p.push_back(t);
  return p;
}

void Networks::Save(torch::serialize::OutputArchive& archive) const {
  const std::vector<int64_t> values = OptionValues(options);
  for (size_t i = 0; i < values.size(); ++i) archive.write(kOptionKeys[i], c10::IValue(values[i]));
  const std::pair<const char*, const torch::nn::Module*> modules[] = {
      {"E", encoder.get()},
      {"D_A", decoder_a.get()},
      {"D_B", decoder_b.get()},
      {"G_image", image_disc.get()},
      {"G_latent", latent_disc.get()}};
  for (const auto& [key, module] : modules) {
    torch::serialize::OutputArchive sub;
    module->save(sub);
    archive.write(key, sub);
  }
}

absl::StatusOr<ModelOptions> ReadModelOptions(torch::serialize::InputArchive& archive) {
  std::vector<int64_t> v;
  for (const char* key : kOptionKeys) {
    c10::IValue value;
    if (!archive.try_read(key, value) || !value.isInt()) {
      return absl::InvalidArgumentError(
          absl::StrCat("not a deepfake model/checkpoint: missing '", key, "'"));
    }
    v.push_back(value.toInt());
  }
  ModelOptions m;
  m.resolution = v[0];
  m.latent_dim = v[1];
  m.encoder_width = v[2];
  m.decoder_width = v[3];
  m.max_channels = v[4];
  m.bottleneck_max = v[5];
  m.decoder_res_blocks = v[6] != 0;
  m.image_disc_width = v[7];
  m.latent_disc_hidden = v[8];
  if (absl::Status s = m.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("deepfake model has bad stored options: ", s.message()));
  }
  return m;
}

void LoadNetworkWeights(torch::serialize::InputArchive& archive, Networks& nets) {
  const std::pair<const char*, torch::nn::Module*> modules[] = {
      {"E", nets.encoder.get()},
      {"D_A", nets.decoder_a.get()},
      {"D_B", nets.decoder_b.get()},
      {"G_image", nets.image_disc.get()},
      {"G_latent", nets.latent_disc.get()}};
  for (const auto& [key, module] : modules) {
    torch::serialize::InputArchive sub;
    archive.read(key, sub);
    module->load(sub);
  }
}

}  // namespace avatar::deepfake

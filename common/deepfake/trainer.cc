// Trainer: the training step of METHOD.md §3 and its loop, checkpoints and previews. The
// step mirrors bench_train.py op for op (keep them in sync).
#include "common/deepfake/trainer.h"

#include <ATen/CPUGeneratorImpl.h>

#include <chrono>
#include <deque>
#include <mutex>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/deepfake/networks.h"
#include "common/deepfake/ops.h"
#include "common/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"

namespace avatar::deepfake {
namespace {

constexpr char kCheckpointFormat[] = "avatar.deepfake.checkpoint.v1";
constexpr char kModelFormat[] = "avatar.deepfake.model.v1";
constexpr int kRateWindow = 20;  // steps averaged for it/s

using Clock = std::chrono::steady_clock;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

// Module constructors draw initial weights from torch's global generator: serialise
// seeding + construction so concurrent trainers stay reproducible.
std::mutex& InitMutex() {
  static std::mutex m;
  return m;
}

bool SameModel(const ModelOptions& x, const ModelOptions& y) {
  return x.resolution == y.resolution && x.latent_dim == y.latent_dim &&
         x.encoder_width == y.encoder_width && x.decoder_width == y.decoder_width &&
         x.max_channels == y.max_channels && x.bottleneck_max == y.bottleneck_max &&
         x.decoder_res_blocks == y.decoder_res_blocks &&
         x.image_disc_width == y.image_disc_width &&
         x.latent_disc_hidden == y.latent_disc_hidden;
}

torch::optim::AdamOptions AdamFor(const TrainOptions& o) {
  return torch::optim::AdamOptions(o.learning_rate).betas({o.beta1, o.beta2});
}

torch::Tensor Masked(const torch::Tensor& x, const torch::Tensor& mask) {
  return mask.defined() ? x * mask : x;
}

}  // namespace

struct Trainer::Impl {
  Impl(const TrainOptions& o, TrainerStorage s, Networks n)
      : options(o),
        storage(std::move(s)),
        nets(std::move(n)),
        opt_ae(nets.AutoencoderParameters(), AdamFor(o)),
        opt_gi(nets.image_disc->parameters(), AdamFor(o)),
        opt_gl(nets.latent_disc->parameters(), AdamFor(o)),
        gen(at::detail::createCPUGenerator(o.seed * 2654435761ULL + 12345)) {}

  torch::Tensor Recon(const torch::Tensor& pred, const torch::Tensor& target,
                      const torch::Tensor& mask, const torch::Tensor& priority) const {
    const LossOptions& l = options.loss;
    torch::Tensor loss = MaskedL1(pred, target, mask, l.outside_mask_weight);
    if (l.recon_l1_weight != 1.0) loss = loss * l.recon_l1_weight;
    if (l.recon_dssim_weight > 0) {
      loss = loss + l.recon_dssim_weight *
                        MaskedDssim(pred, target, mask, l.outside_mask_weight, l.dssim_window);
    }
    if (priority.defined() && l.priority_weight > 0) {
      loss = loss + l.priority_weight * MaskedL1(pred, target, priority, 0.0);
    }
    return loss;
  }

  struct AugmentedWithPriority : Augmented {
    torch::Tensor priority;  // target-aligned, or undefined
  };
  // Augment() with the priority maps carried as a second mask channel, so they take the
  // same random transform as the target (and the same generator draws as without them).
  AugmentedWithPriority AugmentBoth(const torch::Tensor& x, const torch::Tensor& mask,
                                    const torch::Tensor& priority, const AugmentOptions& o) {
    AugmentedWithPriority out;
    if (!priority.defined()) {
      static_cast<Augmented&>(out) = Augment(x, mask, o, gen);
      return out;
    }
    const torch::Tensor first = mask.defined() ? mask : torch::ones_like(priority);
    static_cast<Augmented&>(out) = Augment(x, torch::cat({first, priority}, 1), o, gen);
    out.priority = out.mask.narrow(1, 1, 1);
    out.mask = mask.defined() ? out.mask.narrow(1, 0, 1) : torch::Tensor();
    return out;
  }

  TrainLosses StepOrThrow(const CancelToken* cancel);
  void Save(torch::serialize::OutputArchive& ar) const;

  TrainOptions options;
  TrainerStorage storage;
  Networks nets;
  torch::optim::Adam opt_ae, opt_gi, opt_gl;
  at::Generator gen;  // batch sampling + augmentation
  torch::Tensor data_a, data_b, mask_a, mask_b;  // uint8; masks may be undefined
  torch::Tensor priority_a, priority_b;           // uint8 or undefined
  int64_t step = 0;
};

TrainLosses Trainer::Impl::StepOrThrow(const CancelToken* cancel) {
  const Interrupter stop(cancel);
  const LossOptions& l = options.loss;
  const int64_t n = options.batch_size;
  const torch::Tensor ia = torch::randint(0, data_a.size(0), {n}, gen);
  const torch::Tensor ib = torch::randint(0, data_b.size(0), {n}, gen);
  const torch::Tensor a = data_a.index_select(0, ia).to(torch::kFloat).div_(255);
  const torch::Tensor b = data_b.index_select(0, ib).to(torch::kFloat).div_(255);
  torch::Tensor ma, mb;
  if (mask_a.defined()) ma = mask_a.index_select(0, ia).to(torch::kFloat).div_(255);
  if (mask_b.defined()) mb = mask_b.index_select(0, ib).to(torch::kFloat).div_(255);
  torch::Tensor pa, pb;
  if (priority_a.defined()) pa = priority_a.index_select(0, ia).to(torch::kFloat).div_(255);
  if (priority_b.defined()) pb = priority_b.index_select(0, ib).to(torch::kFloat).div_(255);
  const AugmentedWithPriority aug_a = AugmentBoth(a, ma, pa, options.augment_a);
  const AugmentedWithPriority aug_b = AugmentBoth(b, mb, pb, options.augment_b);

  // One encoder call for both sides (no batch statistics anywhere, so this is exact).
  const torch::Tensor z = nets.encoder->forward(torch::cat({aug_a.input, aug_b.input}), stop);
  const torch::Tensor za = z.narrow(0, 0, n), zb = z.narrow(0, n, n);
  const torch::Tensor ra = nets.decoder_a->forward(za, stop);
  const torch::Tensor rb = nets.decoder_b->forward(zb, stop);
  TrainLosses out;
  const torch::Tensor recon_a = Recon(ra, aug_a.target, aug_a.mask, aug_a.priority);
  const torch::Tensor recon_b = Recon(rb, aug_b.target, aug_b.mask, aug_b.priority);
  torch::Tensor loss = recon_a + recon_b;
  const bool gan = step >= l.gan_warmup_steps;
  const torch::Tensor fake = Masked(ra, aug_a.mask), real = Masked(aug_a.target, aug_a.mask);
  torch::Tensor adv_img, adv_lat;
  if (gan) {
    // D_A maximises f_image and E maximises f_latent; with discriminator outputs in (0, 1)
    // that is minimising the same norms with the labels swapped (identical gradients for
    // the L1 norm, since ||x|| = 1 - ||1 - x|| there).
    adv_img = GanDistance(nets.image_disc->forward(fake), 1, l.gan_norm);
    adv_lat = GanDistance(nets.latent_disc->forward(za), 0, l.gan_norm) +
              GanDistance(nets.latent_disc->forward(zb), 1, l.gan_norm);
    loss = loss + l.image_gan_weight * adv_img + l.latent_gan_weight * adv_lat;
  }
  opt_ae.zero_grad();
  loss.backward();
  // Last cancellation point: from here on the step mutates state and must complete.
  if (cancel != nullptr && cancel->cancelled()) throw StepInterrupted();
  opt_ae.step();
  if (gan) {
    const torch::Tensor f_image =
        DiscriminatorObjective(nets.image_disc->forward(fake.detach()),
                               nets.image_disc->forward(real), l.gan_norm);
    opt_gi.zero_grad();
    f_image.backward();
    opt_gi.step();
    const torch::Tensor f_latent =
        DiscriminatorObjective(nets.latent_disc->forward(zb.detach()),
                               nets.latent_disc->forward(za.detach()), l.gan_norm);
    opt_gl.zero_grad();
    f_latent.backward();
    opt_gl.step();
    out.image_gan_gen = adv_img.item<double>();
    out.latent_gan_enc = adv_lat.item<double>();
    out.f_image = f_image.item<double>();
    out.f_latent = f_latent.item<double>();
  }
  out.recon_a = recon_a.item<double>();
  out.recon_b = recon_b.item<double>();
  out.total = loss.item<double>();
  ++step;
  return out;
}

void Trainer::Impl::Save(torch::serialize::OutputArchive& ar) const {
  ar.write("format", c10::IValue(std::string(kCheckpointFormat)));
  nets.Save(ar);
  const std::pair<const char*, const torch::optim::Optimizer*> opts[] = {
      {"opt_ae", &opt_ae}, {"opt_image_disc", &opt_gi}, {"opt_latent_disc", &opt_gl}};
  for (const auto& [key, opt] : opts) {
    torch::serialize::OutputArchive sub;
    opt->save(sub);
    ar.write(key, sub);
  }
  ar.write("step", c10::IValue(step));
  ar.write("rng/augment", gen.get_state(), /*is_buffer=*/true);
  ar.write("rng/torch_default", at::detail::getDefaultCPUGenerator().get_state(), true);
  ar.write("train/seed", c10::IValue(static_cast<int64_t>(options.seed)));
  ar.write("train/batch_size", c10::IValue(static_cast<int64_t>(options.batch_size)));
}

Trainer::Trainer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Trainer::~Trainer() = default;

absl::StatusOr<std::unique_ptr<Trainer>> Trainer::Create(const TrainOptions& options,
                                                         const TrainingData& data,
                                                         TrainerStorage storage) {
  RETURN_IF_ERROR(options.Validate());
  if (data.a.empty() || data.b.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("training needs images on both sides; got ",
                                                   data.a.size(), " A and ", data.b.size(),
                                                   " B images"));
  }
  if ((!data.mask_a.empty() && data.mask_a.size() != data.a.size()) ||
      (!data.mask_b.empty() && data.mask_b.size() != data.b.size())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "masks must be absent or one per image: ", data.mask_a.size(), " masks for ",
        data.a.size(), " A images, ", data.mask_b.size(), " for ", data.b.size(), " B"));
  }
  if ((!data.priority_a.empty() && data.priority_a.size() != data.a.size()) ||
      (!data.priority_b.empty() && data.priority_b.size() != data.b.size())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "priority maps must be absent or one per image: ", data.priority_a.size(), " for ",
        data.a.size(), " A images, ", data.priority_b.size(), " for ", data.b.size(), " B"));
  }
  if (storage.store != nullptr && storage.checkpoint_key.empty()) {
    return absl::InvalidArgumentError("TrainerStorage has a store but no checkpoint_key");
  }
  const int res = options.model.resolution;
  std::unique_ptr<Impl> impl;
  torch::Tensor ta, tb, tma, tmb, tpa, tpb;
  ASSIGN_OR_RETURN(ta, ImagesToTensor(data.a, res, "a"));
  ASSIGN_OR_RETURN(tb, ImagesToTensor(data.b, res, "b"));
  if (!data.mask_a.empty()) {
    ASSIGN_OR_RETURN(tma, MasksToTensor(data.mask_a, res, "mask_a"));
  }
  if (!data.mask_b.empty()) {
    ASSIGN_OR_RETURN(tmb, MasksToTensor(data.mask_b, res, "mask_b"));
  }
  if (!data.priority_a.empty()) {
    ASSIGN_OR_RETURN(tpa, MasksToTensor(data.priority_a, res, "priority_a"));
  }
  if (!data.priority_b.empty()) {
    ASSIGN_OR_RETURN(tpb, MasksToTensor(data.priority_b, res, "priority_b"));
  }
  RETURN_IF_ERROR(TorchCall("building the deepfake networks", [&] {
    SetTorchThreads(options.num_threads);
    std::lock_guard<std::mutex> lock(InitMutex());
    torch::manual_seed(options.seed);
    impl = std::make_unique<Impl>(options, std::move(storage), Networks(options.model));
  }));
  impl->data_a = ta;
  impl->data_b = tb;
  impl->mask_a = tma;
  impl->mask_b = tmb;
  impl->priority_a = tpa;
  impl->priority_b = tpb;
  return std::unique_ptr<Trainer>(new Trainer(std::move(impl)));
}

absl::StatusOr<TrainLosses> Trainer::Step(const CancelToken* cancel) {
  Impl& m = *impl_;
  const torch::Tensor rng_before = m.gen.get_state();
  auto interrupted = [&] {
    m.gen.set_state(rng_before);  // the step never happened
    return absl::CancelledError(absl::StrCat("training step ", m.step + 1, " cancelled"));
  };
  try {
    SetTorchThreads(m.options.num_threads);
    return m.StepOrThrow(cancel);
  } catch (const StepInterrupted&) {
    return interrupted();
  } catch (const std::exception& e) {
    // Autograd may wrap a hook's exception; the token tells what happened.
    if (cancel != nullptr && cancel->cancelled()) return interrupted();
    return absl::InternalError(absl::StrCat("training step ", m.step + 1, ": ", e.what()));
  }
}

absl::StatusOr<TrainProgress> Trainer::Run(const CancelToken* cancel, const RunCallbacks& cb) {
  Impl& m = *impl_;
  const TrainOptions& o = m.options;
  const Clock::time_point start = Clock::now();
  std::deque<double> recent;
  double recent_sum = 0;
  TrainProgress p;
  p.max_steps = o.max_steps;
  p.step = m.step;
  auto on_cancel = [&]() -> absl::Status {
    std::string where;
    if (m.storage.store != nullptr) {
      RETURN_IF_ERROR(WriteCheckpoint());
      where = absl::StrCat("; checkpoint written to ", m.storage.checkpoint_key);
    }
    return absl::CancelledError(absl::StrCat("training cancelled at step ", m.step, where));
  };
  while (true) {
    const double elapsed = Seconds(Clock::now() - start);
    if (o.max_steps > 0 && m.step >= o.max_steps) break;
    if (o.max_wall_s > 0 && elapsed >= o.max_wall_s) break;
    if (cancel != nullptr && cancel->cancelled()) return on_cancel();
    const Clock::time_point t0 = Clock::now();
    absl::StatusOr<TrainLosses> losses = Step(cancel);
    if (absl::IsCancelled(losses.status())) return on_cancel();
    if (!losses.ok()) return losses.status();
    const double dt = Seconds(Clock::now() - t0);
    recent.push_back(dt);
    recent_sum += dt;
    if (recent.size() > kRateWindow) {
      recent_sum -= recent.front();
      recent.pop_front();
    }
    p.step = m.step;
    p.losses = *losses;
    p.elapsed_s = Seconds(Clock::now() - start);
    p.it_per_s = recent_sum > 0 ? recent.size() / recent_sum : 0;
    double fraction = 0;
    p.eta_s = 0;
    if (o.max_steps > 0 && p.it_per_s > 0) {
      p.eta_s = (o.max_steps - m.step) / p.it_per_s;
      fraction = static_cast<double>(m.step) / o.max_steps;
    }
    if (o.max_wall_s > 0) {
      const double left = std::max(0.0, o.max_wall_s - p.elapsed_s);
      p.eta_s = o.max_steps > 0 ? std::min(p.eta_s, left) : left;
      fraction = std::max(fraction, p.elapsed_s / o.max_wall_s);
    }
    if (cb.on_step) cb.on_step(p);
    if (cb.progress) {
      cb.progress(std::min(1.0, fraction),
                  absl::StrFormat("step %d: recon A %.4f B %.4f, f_image %.3f, f_latent %.3f, "
                                  "%.2f it/s, ETA %.0f s",
                                  m.step, p.losses.recon_a, p.losses.recon_b, p.losses.f_image,
                                  p.losses.f_latent, p.it_per_s, p.eta_s));
    }
    if (o.checkpoint_every > 0 && m.step % o.checkpoint_every == 0 &&
        m.storage.store != nullptr) {
      RETURN_IF_ERROR(WriteCheckpoint());
    }
    if (o.preview_every > 0 && m.step % o.preview_every == 0 &&
        (cb.on_preview || (m.storage.store != nullptr && !m.storage.preview_prefix.empty()))) {
      ASSIGN_OR_RETURN(std::string png, RenderPreviewPng());
      if (m.storage.store != nullptr && !m.storage.preview_prefix.empty()) {
        RETURN_IF_ERROR(WriteObject(
            *m.storage.store,
            absl::StrFormat("%s/step_%08d.png", m.storage.preview_prefix, m.step), png));
      }
      if (cb.on_preview) cb.on_preview(m.step, png);
    }
  }
  if (m.storage.store != nullptr) RETURN_IF_ERROR(WriteCheckpoint());
  return p;
}

absl::StatusOr<std::string> Trainer::SaveCheckpoint() const {
  std::string bytes;
  RETURN_IF_ERROR(TorchCall("saving the deepfake checkpoint", [&] {
    torch::serialize::OutputArchive ar;
    impl_->Save(ar);
    bytes = ArchiveToBytes(ar);
  }));
  return bytes;
}

absl::Status Trainer::RestoreCheckpoint(const std::string& bytes) {
  Impl& m = *impl_;
  torch::serialize::InputArchive ar;
  try {
    ArchiveFromBytes(bytes, ar);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("deepfake checkpoint (", bytes.size(), " bytes) is unreadable: ", e.what()));
  }
  c10::IValue format;
  if (!ar.try_read("format", format) || !format.isString() ||
      format.toStringRef() != kCheckpointFormat) {
    return absl::InvalidArgumentError(
        absl::StrCat("not a deepfake training checkpoint (want format ", kCheckpointFormat,
                     "; a model export cannot resume training)"));
  }
  ASSIGN_OR_RETURN(ModelOptions stored, ReadModelOptions(ar));
  if (!SameModel(stored, m.options.model)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "checkpoint architecture differs from this run's ModelOptions (checkpoint resolution ",
        stored.resolution, ", latent ", stored.latent_dim, "; run resolution ",
        m.options.model.resolution, ", latent ", m.options.model.latent_dim, ")"));
  }
  return TorchCall("restoring the deepfake checkpoint", [&] {
    LoadNetworkWeights(ar, m.nets);
    const std::pair<const char*, torch::optim::Optimizer*> opts[] = {
        {"opt_ae", &m.opt_ae}, {"opt_image_disc", &m.opt_gi}, {"opt_latent_disc", &m.opt_gl}};
    for (const auto& [key, opt] : opts) {
      torch::serialize::InputArchive sub;
      ar.read(key, sub);
      opt->load(sub);
    }
    c10::IValue step;
    ar.read("step", step);
    m.step = step.toInt();
    torch::Tensor state;
    ar.read("rng/augment", state, /*is_buffer=*/true);
    m.gen.set_state(state);
    ar.read("rng/torch_default", state, true);
    at::Generator global = at::detail::getDefaultCPUGenerator();  // shares the impl
    global.set_state(state);
  });
}

absl::Status Trainer::WriteCheckpoint() {
  if (impl_->storage.store == nullptr) {
    return absl::FailedPreconditionError("WriteCheckpoint: the trainer has no object store");
  }
  ASSIGN_OR_RETURN(std::string bytes, SaveCheckpoint());
  return Annotate(WriteObject(*impl_->storage.store, impl_->storage.checkpoint_key, bytes),
                  absl::StrCat("writing checkpoint ", impl_->storage.checkpoint_key));
}

absl::StatusOr<bool> Trainer::ResumeFromStore() {
  if (impl_->storage.store == nullptr) {
    return absl::FailedPreconditionError("ResumeFromStore: the trainer has no object store");
  }
  absl::StatusOr<std::string> bytes =
      ReadObject(*impl_->storage.store, impl_->storage.checkpoint_key);
  if (absl::IsNotFound(bytes.status())) return false;
  if (!bytes.ok()) return bytes.status();
  RETURN_IF_ERROR(RestoreCheckpoint(*bytes));
  return true;
}

absl::StatusOr<std::string> Trainer::ExportModel() const {
  std::string bytes;
  RETURN_IF_ERROR(TorchCall("exporting the deepfake model", [&] {
    torch::serialize::OutputArchive ar;
    ar.write("format", c10::IValue(std::string(kModelFormat)));
    impl_->nets.Save(ar);
    bytes = ArchiveToBytes(ar);
  }));
  return bytes;
}

absl::StatusOr<std::string> Trainer::RenderPreviewPng() const {
  Impl& m = *impl_;  // forward() is non-const; rendering does not change the state
  std::vector<uchar> png;
  RETURN_IF_ERROR(TorchCall("rendering the training preview", [&] {
    torch::NoGradGuard no_grad;
    const int64_t n = std::min<int64_t>(
        {m.options.preview_count, m.data_a.size(0), m.data_b.size(0)});
    const torch::Tensor a = m.data_a.narrow(0, 0, n).to(torch::kFloat).div(255);
    const torch::Tensor b = m.data_b.narrow(0, 0, n).to(torch::kFloat).div(255);
    const torch::Tensor za = m.nets.encoder->forward(a), zb = m.nets.encoder->forward(b);
    const cv::Mat grid =
        PreviewGrid({a, m.nets.decoder_a->forward(za), b, m.nets.decoder_b->forward(zb),
                     m.nets.decoder_a->forward(zb), m.nets.decoder_b->forward(za)});
    cv::imencode(".png", grid, png);
  }));
  return std::string(png.begin(), png.end());
}

int64_t Trainer::step() const { return impl_->step; }
const TrainOptions& Trainer::options() const { return impl_->options; }

}  // namespace avatar::deepfake

#include "common/deepfake/options.h"

#include <vector>

#include "absl/strings/str_cat.h"

namespace avatar::deepfake {
namespace {

absl::Status Invalid(absl::string_view what) { return absl::InvalidArgumentError(what); }

// FLOPs (2 x multiply-adds) of each weight layer of a module for one sample, in order.
std::vector<double> EncoderLayerFlops(const ModelOptions& m) {
  std::vector<double> f;
  int c_in = 3, side = m.resolution;
  for (int i = 0; i < m.Stages(); ++i) {
    const int c = std::min(m.encoder_width << i, m.max_channels);
    side /= 2;
    f.push_back(2.0 * c_in * c * 25 * side * side);
    c_in = c;
  }
  f.push_back(2.0 * c_in * side * side * m.latent_dim);
  return f;
}

std::vector<double> DecoderLayerFlops(const ModelOptions& m) {
  std::vector<double> f;
  const int n = m.Stages();
  int side = m.BottleneckSide();
  int c_in = std::min(m.decoder_width << n, m.max_channels);
  f.push_back(2.0 * m.latent_dim * c_in * side * side);
  for (int j = 0; j < n; ++j) {
    const int c = std::min(m.decoder_width << (n - 1 - j), m.max_channels);
    f.push_back(2.0 * c_in * 4 * c * 9 * side * side);  // conv before the pixel shuffle
    side *= 2;
    if (m.decoder_res_blocks) {
      f.push_back(2.0 * c * c * 9 * side * side);
      f.push_back(2.0 * c * c * 9 * side * side);
    }
    c_in = c;
  }
  f.push_back(2.0 * c_in * 3 * side * side);
  return f;
}

std::vector<double> ImageDiscLayerFlops(const ModelOptions& m) {
  const int w = m.image_disc_width;
  const int r = m.resolution;
  return {2.0 * 3 * w * 16 * (r / 2) * (r / 2), 2.0 * w * 2 * w * 16 * (r / 4) * (r / 4),
          2.0 * 2 * w * 4 * w * 16 * (r / 8) * (r / 8), 2.0 * 4 * w * 9 * (r / 8) * (r / 8)};
}

std::vector<double> LatentDiscLayerFlops(const ModelOptions& m) {
  const double h = m.latent_disc_hidden;
  return {2.0 * m.latent_dim * h, 2.0 * h * h, 2.0 * h};
}

double Sum(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s;
}

}  // namespace

int ModelOptions::Stages() const {
  int k = 0;
  while ((resolution >> k) > bottleneck_max && resolution % (1 << (k + 1)) == 0) ++k;
  return k;
}

int ModelOptions::BottleneckSide() const { return resolution >> Stages(); }

absl::Status Int8Options::Validate() const {
  if (!(range_percentile > 50 && range_percentile <= 100)) {
    return Invalid(absl::StrCat("range_percentile must be in (50, 100], got ", range_percentile));
  }
  if (winograd_min_channels < 0) {
    return Invalid(absl::StrCat("winograd_min_channels must be >= 0, got ",
                                winograd_min_channels));
  }
  if (max_calibration_images < 1) {
    return Invalid(absl::StrCat("max_calibration_images must be >= 1, got ",
                                max_calibration_images));
  }
  return absl::OkStatus();
}

absl::Status ModelOptions::Validate() const {
  if (resolution < 32 || resolution > 512 || resolution % 16 != 0) {
    return Invalid(absl::StrCat("resolution must be a multiple of 16 in [32, 512] (64, 128, "
                                "256 or 384 are the intended sizes), got ",
                                resolution));
  }
  if (latent_dim < 8 || latent_dim > 4096) {
    return Invalid(absl::StrCat("latent_dim must be in [8, 4096], got ", latent_dim));
  }
  if (encoder_width < 4 || decoder_width < 4 || max_channels < 4 || max_channels > 2048) {
    return Invalid(absl::StrCat("encoder_width, decoder_width must be >= 4 and max_channels in "
                                "[4, 2048], got ",
                                encoder_width, ", ", decoder_width, ", ", max_channels));
  }
  if (bottleneck_max < 2 || bottleneck_max > 16) {
    return Invalid(absl::StrCat("bottleneck_max must be in [2, 16], got ", bottleneck_max));
  }
  if (image_disc_width < 4 || latent_disc_hidden < 4) {
    return Invalid(absl::StrCat("image_disc_width and latent_disc_hidden must be >= 4, got ",
                                image_disc_width, ", ", latent_disc_hidden));
  }
  return absl::OkStatus();
}

absl::Status LossOptions::Validate() const {
  if (recon_l1_weight < 0 || recon_dssim_weight < 0 || image_gan_weight < 0 ||
      latent_gan_weight < 0 || outside_mask_weight < 0 || outside_mask_weight > 1 ||
      !(priority_weight >= 0)) {
    return Invalid("loss weights must be >= 0 (outside_mask_weight in [0, 1])");
  }
  if (recon_l1_weight + recon_dssim_weight <= 0) {
    return Invalid("recon_l1_weight + recon_dssim_weight must be > 0");
  }
  if (dssim_window < 3 || dssim_window % 2 == 0) {
    return Invalid(absl::StrCat("dssim_window must be odd and >= 3, got ", dssim_window));
  }
  if (gan_warmup_steps < 0) return Invalid("gan_warmup_steps must be >= 0");
  return absl::OkStatus();
}

absl::Status AugmentOptions::Validate() const {
  if (rotation_deg < 0 || rotation_deg > 180 || scale < 0 || scale >= 0.5 || shift < 0 ||
      shift > 0.5 || warp < 0 || warp > 0.2 || brightness < 0 || brightness > 0.5 ||
      contrast < 0 || contrast >= 1 || channel_gain < 0 || channel_gain >= 1) {
    return Invalid(
        "augmentation ranges: rotation_deg in [0,180], scale in [0,0.5), shift in [0,0.5], "
        "warp in [0,0.2], brightness in [0,0.5], contrast and channel_gain in [0,1)");
  }
  if (warp_cells < 2 || warp_cells > 32) {
    return Invalid(absl::StrCat("warp_cells must be in [2, 32], got ", warp_cells));
  }
  return absl::OkStatus();
}

absl::Status TrainOptions::Validate() const {
  if (absl::Status s = model.Validate(); !s.ok()) return s;
  if (absl::Status s = loss.Validate(); !s.ok()) return s;
  if (absl::Status s = augment_a.Validate(); !s.ok()) return s;
  if (absl::Status s = augment_b.Validate(); !s.ok()) return s;
  if (batch_size < 1 || batch_size > 1024) {
    return Invalid(absl::StrCat("batch_size must be in [1, 1024], got ", batch_size));
  }
  if (!(learning_rate > 0 && learning_rate < 1)) {
    return Invalid(absl::StrCat("learning_rate must be in (0, 1), got ", learning_rate));
  }
  if (!(beta1 >= 0 && beta1 < 1 && beta2 >= 0 && beta2 < 1)) {
    return Invalid("beta1 and beta2 must be in [0, 1)");
  }
  if (max_steps < 0) return Invalid("max_steps must be >= 0");
  if (max_steps == 0 && max_wall_s <= 0) {
    return Invalid("set max_steps > 0 or max_wall_s > 0: training needs a budget");
  }
  if (checkpoint_every < 0 || preview_every < 0) {
    return Invalid("checkpoint_every and preview_every must be >= 0");
  }
  if (preview_count < 1 || preview_count > 64) {
    return Invalid(absl::StrCat("preview_count must be in [1, 64], got ", preview_count));
  }
  if (num_threads < 0 || num_threads > 256) {
    return Invalid(absl::StrCat("num_threads must be in [0, 256], got ", num_threads));
  }
  return absl::OkStatus();
}

int64_t TrainingStepFlops(const TrainOptions& o, bool gan_active) {
  const ModelOptions& m = o.model;
  const double n = o.batch_size;
  const std::vector<double> e = EncoderLayerFlops(m), d = DecoderLayerFlops(m);
  // Forward + backward (input and weight gradients = 2 x forward), except that the first
  // layer of a module fed by data needs no input gradient.
  const double enc = 2 * n * (3 * Sum(e) - e.front());
  const double dec = 2 * n * 3 * Sum(d);  // D_A on n, D_B on n
  double total = enc + dec;
  if (gan_active) {
    const std::vector<double> gi = ImageDiscLayerFlops(m), gl = LatentDiscLayerFlops(m);
    // Generator pass: G_image on n fakes, G_latent on 2n codes, full backward.
    total += n * 3 * Sum(gi) + 2 * n * 3 * Sum(gl);
    // Discriminator passes: real + fake (2n each), no input gradient for the first layer.
    total += 2 * n * (3 * Sum(gi) - gi.front()) + 2 * n * (3 * Sum(gl) - gl.front());
  }
  return static_cast<int64_t>(total);
}

int64_t EncodeDecodeFlops(const ModelOptions& m) {
  return static_cast<int64_t>(Sum(EncoderLayerFlops(m)) + Sum(DecoderLayerFlops(m)));
}

int64_t EncodeFlops(const ModelOptions& m) {
  return static_cast<int64_t>(Sum(EncoderLayerFlops(m)));
}

}  // namespace avatar::deepfake

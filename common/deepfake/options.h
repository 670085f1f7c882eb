// Options for the deepfake network of METHOD.md §3 (shared encoder E, decoders D_A and D_B,
// image and latent discriminators): architecture, losses, augmentation and training. Also
// the analytic FLOP count used for the model-FLOP-utilisation benchmark. Torch-free.
#ifndef AVATAR_COMMON_DEEPFAKE_OPTIONS_H_
#define AVATAR_COMMON_DEEPFAKE_OPTIONS_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"

namespace avatar::deepfake {

// Architecture (DeepFaceLab "DF"-style; see networks.h for the layer list and why).
struct ModelOptions {
  // Square crop side in px. The paper uses 384 (appearance) and 256 (motion); CPU runs use
  // 64 or 128. Any multiple of 16 in [32, 512] is accepted.
  int resolution = 64;
  // Size of the shared latent code E(I) (paper: 512).
  int latent_dim = 512;
  // Channels of the first encoder conv; doubles per stride-2 stage up to max_channels.
  int encoder_width = 32;
  // Channels of the last (full-resolution) decoder stage; doubles per stage inwards.
  int decoder_width = 32;
  int max_channels = 256;
  // The encoder halves the image until its side is <= this (and still divides it), so
  // 64 -> 4x4, 128 -> 4x4, 256 -> 4x4, 384 -> 3x3: the dense bottleneck stays small.
  int bottleneck_max = 4;
  // One residual block after each pixel-shuffle upscale (DFL decoders have them).
  bool decoder_res_blocks = true;
  // First-layer channels of the PatchGAN image discriminator G_image.
  int image_disc_width = 16;
  // Hidden width of the MLP latent discriminator G_latent.
  int latent_disc_hidden = 256;

  absl::Status Validate() const;
  // Number of stride-2 encoder stages (= pixel-shuffle decoder stages).
  int Stages() const;
  // Spatial side of the bottleneck feature map: resolution >> Stages().
  int BottleneckSide() const;
};

// Int8 inference of a trained model (DeepfakeModel::Int8, quantized.h).
struct Int8Options {
  // Activations use 7 of the 8 bits (and the first encoder convolution, whose 8-bit input
  // is exact, 7-bit weights), so that the u8 x s8 pair sums of AVX2's int8 multiply
  // (vpmaddubsw, 16-bit) cannot saturate. CPUs with VNNI would not need it.
  bool reduce_range = true;
  // The decoders run in int8 always; the encoder only when this is set. Its latents feed
  // the regressor directly: with a regressor trained on the int8 chain, the held-out
  // frames' jawOpen error of two tracked clips was 0.095 / 0.109 with the encoder in int8
  // against 0.042 / 0.069 with the decoders alone (docs/PERFORMANCE.md, session 16), for
  // 0.78 of the chain's 5.55 GFLOP per 128² frame.
  bool quantize_encoder = false;
  // The 3x3 stride-1 convolutions with at least this many input channels run in float
  // through a Winograd F(4x4, 3x3) kernel (winograd.h) instead of in int8, with the ops
  // between two of them; 0 runs every convolution in int8. On this project's AVX2 VM the
  // 256-channel layers of the 128² decoder ran up to 2.1x faster so, the 32-64-channel ones
  // slower than in int8, and the regressor's chain a median 1.13x faster at 128
  // (docs/PERFORMANCE.md, session 19). Those layers are exact to float rounding.
  int winograd_min_channels = 128;
  // Each activation's range: its [100 - p, p] percentiles per calibration batch, widened
  // over the batches (100: min and max). Values beyond it clamp. Clipping lost accuracy on
  // the tracked clips (jawOpen 0.089 at 100, 0.105 at 99.99, 0.179 at 99.9): the
  // largest activations carry what the regressor reads.
  double range_percentile = 100;
  // Calibration images used, evenly spaced over the set given.
  int max_calibration_images = 128;

  absl::Status Validate() const;
};

// Norm ||.|| of the GAN terms, over discriminator outputs in (0, 1) (sigmoid).
enum class GanNorm {
  kL1,  // mean |x|: the formula of METHOD.md §3 literally.
  kL2,  // mean x^2: least-squares variant, smoother gradients near the target.
};

struct LossOptions {
  // Reconstruction ||D_X(E(I_X)) - I_X|| on both sides: weight of the (masked) mean L1.
  double recon_l1_weight = 1.0;
  // Extra weight of DSSIM = (1 - SSIM) / 2 (box window), 0 = off. DFL uses L1 + DSSIM.
  double recon_dssim_weight = 0.0;
  int dssim_window = 7;  // px, odd
  // f_image = ||G_image(D_A(E(I_A)))|| + ||1 - G_image(I_A)||; G_image minimises it,
  // D_A maximises it with this weight.
  double image_gan_weight = 0.1;
  // f_latent = ||G_latent(E(I_B))|| + ||1 - G_latent(E(I_A))||; G_latent minimises it,
  // E maximises it with this weight.
  double latent_gan_weight = 0.1;
  // GAN terms are off (and discriminators frozen) for the first steps, so the
  // discriminators do not fight an autoencoder that still outputs blur.
  int64_t gan_warmup_steps = 200;
  GanNorm gan_norm = GanNorm::kL1;
  // Weight of pixels outside the mask in the reconstruction, when masks are given.
  double outside_mask_weight = 0.0;
  // Eyes-and-mouth priority (DeepFaceLab's eyes_mouth_prio), when priority maps are given:
  // this weight x the mean L1 inside the priority region is added to each side's
  // reconstruction. The region is under a tenth of the crop, so without it the autoencoder spends
  // its capacity on skin and hair and reproduces one average mouth (README.md "Priority").
  double priority_weight = 0.0;

  absl::Status Validate() const;
};

// Random augmentation of one side: the target gets a random similarity transform (and
// optional flip) plus colour jitter; the encoder input gets the same plus a smooth random
// warp (DFL's trick: the autoencoder must undo the warp, so it learns faces, not copies).
struct AugmentOptions {
  bool enabled = true;
  double rotation_deg = 10.0;  // uniform in [-x, x]
  double scale = 0.05;         // scale factor uniform in [1 - x, 1 + x]
  double shift = 0.05;         // translation, fraction of half the side, uniform in [-x, x]
  double warp = 0.03;          // warp displacement, fraction of half the side
  int warp_cells = 5;          // warp field control grid (cells x cells), bilinear
  double brightness = 0.1;     // added, uniform in [-x, x]
  double contrast = 0.1;       // factor around the image mean, uniform in [1 - x, 1 + x]
  double channel_gain = 0.05;  // per-RGB-channel gain, uniform in [1 - x, 1 + x]
  // Horizontal flips with probability 1/2. Only where the data allows: a face with an
  // asymmetric feature (parting, mole) or a render/real pair must not be flipped.
  bool allow_flip = false;

  absl::Status Validate() const;
};

struct TrainOptions {
  ModelOptions model;
  LossOptions loss;
  AugmentOptions augment_a;  // real side (I_A)
  AugmentOptions augment_b = [] {
    AugmentOptions b;
    b.enabled = false;  // synthetic renders are already exactly aligned and clean
    return b;
  }();
  int batch_size = 16;  // per side
  // Adam for (E, D_A, D_B), G_image and G_latent (three optimisers, same settings).
  double learning_rate = 5e-5;
  double beta1 = 0.5;
  double beta2 = 0.999;
  // Budget: stop at max_steps total steps (across resumes) or after max_wall_s seconds
  // of this Run() call, whichever comes first; max_wall_s <= 0 means no wall limit.
  int64_t max_steps = 5000;
  double max_wall_s = 0.0;
  int64_t checkpoint_every = 500;  // steps; 0 = only at the end and on cancel
  int64_t preview_every = 500;     // steps; 0 = never
  int preview_count = 4;           // columns of the preview grid
  uint64_t seed = 1;               // model init, batch sampling and augmentation
  int num_threads = 0;             // torch intra-op threads; 0 = all cores

  absl::Status Validate() const;
};

// Analytic multiply-add count x 2 of one training step as Trainer::Step runs it (forward
// and backward of every conv/linear/pixel-shuffle-free layer; backward = 2 x forward for
// layers that need input gradients, 1 x for the first layer). Elementwise ops excluded.
int64_t TrainingStepFlops(const TrainOptions& options, bool gan_active);
// Forward FLOPs of encode + decode of one image.
int64_t EncodeDecodeFlops(const ModelOptions& options);
// Forward FLOPs of the encoder E alone on one image.
int64_t EncodeFlops(const ModelOptions& options);

}  // namespace avatar::deepfake

#endif  // AVATAR_COMMON_DEEPFAKE_OPTIONS_H_

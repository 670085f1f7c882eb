#include "common/diffrender/inverse_render.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace avatar::diffrender {
namespace {

constexpr int kNumPose = 6;

// Adam moments for the stacked parameters [pose (6), weights (52)].
struct Adam {
  Eigen::VectorXd m, v;
  Eigen::VectorXi t;  // steps taken per parameter (bias correction per block)
  explicit Adam(int n) : m(Eigen::VectorXd::Zero(n)), v(Eigen::VectorXd::Zero(n)),
                         t(Eigen::VectorXi::Zero(n)) {}
};

}  // namespace

const std::vector<int>& JawDrivingControls() {
  static const std::vector<int>* const kJaw = new std::vector<int>{
      rig::kJawOpen, rig::kJawLeft, rig::kJawRight, rig::kJawForward, rig::kMouthClose};
  return *kJaw;
}

absl::Status InverseRenderOptions::Validate() const {
  if (levels.empty()) return absl::InvalidArgumentError("InverseRenderOptions.levels is empty");
  for (const SolveLevel& l : levels) {
    if (l.downsample < 1 || l.downsample > 16 || l.epochs < 0 ||
        !(l.sigma_px > 1e-4 && l.sigma_px <= 50)) {
      return absl::InvalidArgumentError(
          "InverseRenderOptions.levels: downsample in [1, 16], epochs >= 0, sigma_px in "
          "(1e-4, 50]");
    }
  }
  if (pose_steps < 0 || jaw_steps < 0 || rest_steps < 0) {
    return absl::InvalidArgumentError("InverseRenderOptions: step counts must be >= 0");
  }
  if (!(lr_angle_rad >= 0 && lr_translation_m >= 0 && lr_depth_m >= 0 && lr_weight >= 0) ||
      !(lr_decay_per_epoch > 0 && lr_decay_per_epoch <= 1)) {
    return absl::InvalidArgumentError(
        "InverseRenderOptions: step sizes must be >= 0 and lr_decay_per_epoch in (0, 1]");
  }
  if (!(adam_beta1 >= 0 && adam_beta1 < 1 && adam_beta2 >= 0 && adam_beta2 < 1)) {
    return absl::InvalidArgumentError("InverseRenderOptions: Adam betas must be in [0, 1)");
  }
  return raster.Validate();
}

absl::StatusOr<render::ImageF> Downsample(const render::ImageF& image, int factor) {
  if (factor < 1 || image.width % factor != 0 || image.height % factor != 0) {
    return absl::InvalidArgumentError(absl::StrCat("cannot downsample a ", image.width, "x",
                                                   image.height, " image by ", factor));
  }
  if (factor == 1) return image;
  render::ImageF out(image.width / factor, image.height / factor, image.channels);
  const float inv = 1.f / (factor * factor);
  for (int y = 0; y < out.height; ++y) {
    for (int x = 0; x < out.width; ++x) {
      float* o = out.at(x, y);
      for (int dy = 0; dy < factor; ++dy) {
        for (int dx = 0; dx < factor; ++dx) {
          const float* i = image.at(x * factor + dx, y * factor + dy);
          for (int c = 0; c < image.channels; ++c) o[c] += i[c] * inv;
        }
      }
    }
  }
  return out;
}

render::Camera DownsampleCamera(const render::Camera& camera, int factor) {
  // Coarse pixel X averages fine pixels [f X, f X + f): its centre is at f X + (f - 1) / 2.
  render::Camera c = camera;
  c.width = camera.width / factor;
  c.height = camera.height / factor;
  c.fx = camera.fx / factor;
  c.fy = camera.fy / factor;
  c.cx = (camera.cx - 0.5 * (factor - 1)) / factor;
  c.cy = (camera.cy - 0.5 * (factor - 1)) / factor;
  return c;
}

absl::StatusOr<std::unique_ptr<InverseRenderer>> InverseRenderer::Create(
    const rig::Rig& rig, const head::HeadMesh& mesh, const render::Camera& camera,
    const InverseRenderOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  if (auto s = camera.Validate(); !s.ok()) return s;
  std::unique_ptr<InverseRenderer> ir(new InverseRenderer());
  ir->options_ = options;
  ir->camera_ = camera;
  for (const SolveLevel& level : options.levels) {
    if (camera.width % level.downsample != 0 || camera.height % level.downsample != 0) {
      return absl::InvalidArgumentError(absl::StrCat("camera size ", camera.width, "x",
                                                     camera.height, " is not divisible by ",
                                                     level.downsample));
    }
    SoftRasterOptions ro = options.raster;
    ro.sigma_px = level.sigma_px;
    auto obj = SegObjective::Create(rig, mesh, DownsampleCamera(camera, level.downsample), ro);
    if (!obj.ok()) return obj.status();
    ir->objectives_.push_back(*std::move(obj));
  }
  return ir;
}

absl::Status InverseRenderer::SetLandmarkAnchor(const LandmarkAnchor& anchor) {
  for (size_t l = 0; l < objectives_.size(); ++l) {
    // Level pixel X covers fine pixels [f X, f X + f): fine u is at (u - (f - 1) / 2) / f.
    const double f = options_.levels[l].downsample;
    LandmarkAnchor a = anchor;
    for (Eigen::Vector2d& t : a.target_px) t = (t.array() - 0.5 * (f - 1)) / f;
    a.scale_px = anchor.scale_px / f;
    if (auto s = objectives_[l]->SetLandmarkAnchor(a); !s.ok()) return s;
  }
  return absl::OkStatus();
}

absl::StatusOr<FrameSolve> InverseRenderer::Solve(const render::ImageF& target,
                                                  const render::ImageF* mask,
                                                  const PoseParams& initial_pose,
                                                  const Eigen::VectorXf& initial_weights,
                                                  const CancelToken* cancel,
                                                  const ProgressFn& progress) {
  if (target.empty()) return absl::InvalidArgumentError("inverse render: target is empty");
  if (target.width != camera_.width || target.height != camera_.height) {
    return absl::InvalidArgumentError(absl::StrCat(
        "inverse render: target is ", target.width, "x", target.height,
        " but the camera is ", camera_.width, "x", camera_.height));
  }
  if (!initial_pose.allFinite()) {
    return absl::InvalidArgumentError("inverse render: initial pose is not finite");
  }
  Eigen::VectorXf weights = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  if (initial_weights.size() != 0) {
    if (auto s = rig::CheckWeights(initial_weights); !s.ok()) return s;
    weights = initial_weights.cwiseMax(0.f).cwiseMin(1.f);
  }
  // Targets per level (validated by SetTarget: size, channels, finiteness).
  for (size_t l = 0; l < objectives_.size(); ++l) {
    const int f = options_.levels[l].downsample;
    auto t = Downsample(target, f);
    if (!t.ok()) return t.status();
    absl::StatusOr<render::ImageF> m;
    if (mask != nullptr) {
      m = Downsample(*mask, f);
      if (!m.ok()) return m.status();
    }
    if (auto s = objectives_[l]->SetTarget(*t, mask != nullptr ? &*m : nullptr); !s.ok()) {
      return s;
    }
  }

  constexpr int kN = kNumPose + rig::kNumArkitShapes;
  Eigen::VectorXd x(kN);
  x.head<kNumPose>() = initial_pose;
  x.tail(rig::kNumArkitShapes) = weights.cast<double>();
  Eigen::VectorXd lr(kN);
  lr.head<3>().setConstant(options_.lr_angle_rad);
  lr.segment<2>(3).setConstant(options_.solve_translation ? options_.lr_translation_m : 0.0);
  lr[5] = options_.solve_translation ? options_.lr_depth_m : 0.0;
  lr.tail(rig::kNumArkitShapes).setConstant(options_.lr_weight);

  // Normalisation groups: 0 angles, 1 translation, 2 jaw controls, 3 other controls.
  std::vector<int> group(kN, 0);
  for (int i = 3; i < kNumPose; ++i) group[i] = 1;
  std::vector<int> pose_block, jaw_block, rest_block;
  for (int i = 0; i < kNumPose; ++i) {
    if (lr[i] > 0) pose_block.push_back(i);
  }
  const std::vector<int>& jaw = JawDrivingControls();
  for (int i = 0; i < rig::kNumArkitShapes; ++i) {
    const bool is_jaw = std::find(jaw.begin(), jaw.end(), i) != jaw.end();
    (is_jaw ? jaw_block : rest_block).push_back(kNumPose + i);
    group[kNumPose + i] = is_jaw ? 2 : 3;
  }
  const std::vector<std::pair<const std::vector<int>*, int>> blocks = {
      {&pose_block, options_.pose_steps},
      {&jaw_block, options_.jaw_steps},
      {&rest_block, options_.rest_steps}};

  FrameSolve result;
  SegEvaluation eval;
  SegObjective& finest = *objectives_.back();
  auto unpack = [&](PoseParams* p, Eigen::VectorXf* w) {
    *p = x.head<kNumPose>();
    *w = x.tail(rig::kNumArkitShapes).cast<float>();
  };
  PoseParams pose;
  unpack(&pose, &weights);
  if (auto s = finest.Evaluate(pose, weights, false, &eval); !s.ok()) return s;
  result.initial_loss = eval.loss;
  result.initial_landmark_loss = eval.landmark_loss;
  result.initial_render = eval.image;
  // The lowest finest-level loss seen so far (keep_best), starting with the start's.
  struct Best {
    Eigen::VectorXd x;
    double loss, landmark_loss;
    int iteration;
  } best{x, eval.loss, eval.landmark_loss, 0};

  int total_epochs = 0;
  for (const SolveLevel& l : options_.levels) total_epochs += l.epochs;
  Adam adam(kN);
  double scale = 1.0;
  int epoch_index = 0;
  const double b1 = options_.adam_beta1, b2 = options_.adam_beta2;
  for (size_t li = 0; li < objectives_.size(); ++li) {
    SegObjective& obj = *objectives_[li];
    for (int epoch = 0; epoch < options_.levels[li].epochs; ++epoch) {
      for (const auto& [block, steps] : blocks) {
        for (int step = 0; step < steps; ++step) {
          if (cancel != nullptr) {
            if (auto s = cancel->Check(); !s.ok()) return s;
          }
          unpack(&pose, &weights);
          if (auto s = obj.Evaluate(pose, weights, true, &eval); !s.ok()) return s;
          ++result.iterations;
          if (&obj == &finest && eval.loss < best.loss) {
            best = {x, eval.loss, eval.landmark_loss, result.iterations};
          }
          // Adam moments per parameter, but each group's steps are normalised by the
          // group's largest second moment: the most sensitive parameter of a group moves
          // by about lr, the others in proportion to their gradients (per-parameter Adam
          // would move weights the image barely constrains just as far).
          double vmax[4] = {0, 0, 0, 0};
          for (int i : *block) {
            const double g = i < kNumPose ? eval.grad_pose[i] : eval.grad_weights[i - kNumPose];
            adam.m[i] = b1 * adam.m[i] + (1 - b1) * g;
            adam.v[i] = b2 * adam.v[i] + (1 - b2) * g * g;
            const int t = ++adam.t[i];
            vmax[group[i]] = std::max(vmax[group[i]], adam.v[i] / (1 - std::pow(b2, t)));
          }
          for (int i : *block) {
            if (vmax[group[i]] <= 0) continue;  // no signal in this group
            const double mh = adam.m[i] / (1 - std::pow(b1, adam.t[i]));
            x[i] -= scale * lr[i] * mh / std::sqrt(vmax[group[i]]);
            if (i >= kNumPose) x[i] = std::clamp(x[i], 0.0, 1.0);
          }
        }
      }
      scale *= options_.lr_decay_per_epoch;
      ++epoch_index;
      if (progress) {
        progress(static_cast<double>(epoch_index) / std::max(1, total_epochs),
                 absl::StrCat("inverse render epoch ", epoch_index, "/", total_epochs,
                              " loss ", eval.loss));
      }
    }
  }
  unpack(&result.pose, &result.weights);
  if (auto s = finest.Evaluate(result.pose, result.weights, false, &eval); !s.ok()) return s;
  result.final_loss = eval.loss;
  result.final_landmark_loss = eval.landmark_loss;
  result.best_iteration = result.iterations + 1;
  if (options_.keep_best && best.loss < result.final_loss) {
    result.pose = best.x.head<kNumPose>();
    result.weights = best.x.tail(rig::kNumArkitShapes).cast<float>();
    result.final_loss = best.loss;
    result.final_landmark_loss = best.landmark_loss;
    result.best_iteration = best.iteration;
  }
  return result;
}

}  // namespace avatar::diffrender

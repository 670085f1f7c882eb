// Regressor: input checks, normalisation, (de)serialisation and batched inference around the
// networks of networks.h and the stages of train.h.
#include "common/regress/regressor.h"

#include <algorithm>
#include <cmath>
#include <mutex>

#include "absl/strings/str_cat.h"
#include "common/regress/networks.h"
#include "common/regress/train.h"
#include "common/util/status_macros.h"

namespace avatar::regress {
namespace {

constexpr int64_t kPredictChunk = 4096;  // rows per forward pass in Predict
// Standard deviations are floored at this fraction of their mean so a dimension that is
// (nearly) constant on the synthetic set does not blow up real embeddings that vary in it.
constexpr double kStdFloorFraction = 1e-2;

// Module constructors draw initial weights from torch's global generator: serialise
// seeding + construction so concurrent trainings stay reproducible.
std::mutex& InitMutex() {
  static std::mutex m;
  return m;
}

absl::Status Bad(absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("regressor training data: ", what));
}

absl::Status CheckAngle(double deg, const char* set, const char* name, size_t i) {
  if (!std::isfinite(deg)) {
    return Bad(absl::StrCat(set, "[", i, "].", name, " is not finite"));
  }
  return absl::OkStatus();
}

absl::Status CheckInputs(const Embeddings& se, const std::vector<SyntheticExample>& syn,
                         const Embeddings& re, const std::vector<RealExample>& real,
                         bool landmark_inputs) {
  if (se.rows() != static_cast<Eigen::Index>(syn.size())) {
    return Bad(absl::StrCat("synthetic_embeddings has ", se.rows(), " rows but there are ",
                            syn.size(), " synthetic examples"));
  }
  if (syn.size() < 2) return Bad(absl::StrCat("need >= 2 synthetic examples, got ", syn.size()));
  if (se.cols() < 1 && !landmark_inputs) {
    return Bad("synthetic_embeddings has no columns (an empty embedding needs landmark_inputs)");
  }
  if (re.rows() != static_cast<Eigen::Index>(real.size())) {
    return Bad(absl::StrCat("real_embeddings has ", re.rows(), " rows but there are ",
                            real.size(), " real examples"));
  }
  if (!real.empty() && re.cols() != se.cols()) {
    return Bad(absl::StrCat("real_embeddings has ", re.cols(),
                            " columns, synthetic_embeddings has ", se.cols()));
  }
  if (!se.allFinite()) return Bad("synthetic_embeddings contains NaN or infinite values");
  if (!real.empty() && !re.allFinite()) {
    return Bad("real_embeddings contains NaN or infinite values");
  }
  for (size_t i = 0; i < syn.size(); ++i) {
    const SyntheticExample& s = syn[i];
    RETURN_IF_ERROR(CheckAngle(s.pitch_deg, "synthetic", "pitch_deg", i));
    RETURN_IF_ERROR(CheckAngle(s.yaw_deg, "synthetic", "yaw_deg", i));
    RETURN_IF_ERROR(CheckAngle(s.roll_deg, "synthetic", "roll_deg", i));
    if (s.weights.size() != kNumControls) {
      return Bad(absl::StrCat("synthetic[", i, "].weights has ", s.weights.size(),
                              " entries, expected ", kNumControls));
    }
    if (!s.weights.allFinite() || s.weights.minCoeff() < 0 || s.weights.maxCoeff() > 1) {
      return Bad(absl::StrCat("synthetic[", i, "].weights must be finite and in [0, 1]"));
    }
    if (!s.landmarks.allFinite()) {
      return Bad(absl::StrCat("synthetic[", i, "].landmarks contains NaN or infinite values"));
    }
  }
  for (size_t i = 0; i < real.size(); ++i) {
    const RealExample& r = real[i];
    if (!r.landmarks.allFinite()) {
      return Bad(absl::StrCat("real[", i, "].landmarks contains NaN or infinite values"));
    }
    if (!r.labelled) continue;
    RETURN_IF_ERROR(CheckAngle(r.pitch_deg, "real", "pitch_deg", i));
    RETURN_IF_ERROR(CheckAngle(r.yaw_deg, "real", "yaw_deg", i));
    RETURN_IF_ERROR(CheckAngle(r.roll_deg, "real", "roll_deg", i));
    if (r.weights.size() != kNumControls || !r.weights.allFinite() ||
        r.weights.minCoeff() < 0 || r.weights.maxCoeff() > 1) {
      return Bad(absl::StrCat("real[", i, "] is labelled: its weights need ", kNumControls,
                              " entries, finite and in [0, 1] (got ", r.weights.size(), ")"));
    }
  }
  return absl::OkStatus();
}

torch::Tensor EmbeddingTensor(const Embeddings& e) {
  if (e.size() == 0) return torch::zeros({e.rows(), e.cols()});
  return torch::from_blob(const_cast<float*>(e.data()), {e.rows(), e.cols()}, torch::kFloat)
      .clone();
}

torch::Tensor LandmarkTensor(const std::vector<const NormalizedLandmarks*>& m) {
  torch::Tensor t = torch::empty({static_cast<int64_t>(m.size()), kLandmarkDim});
  float* out = t.data_ptr<float>();
  for (size_t i = 0; i < m.size(); ++i) {
    std::copy(m[i]->data(), m[i]->data() + kLandmarkDim, out + i * kLandmarkDim);
  }
  return t;
}

// Per-axis deviation [N, 136] of a detector's error on each sample's landmarks, from the
// RMS Euclidean error per landmark as a fraction of the inter-ocular distance (outer eye
// corners 36 to 45, as fit::InterOcularPx, measured on the sample itself).
torch::Tensor LandmarkNoise(const std::vector<const NormalizedLandmarks*>& landmarks,
                            const std::vector<double>& noise_iod, double scale) {
  torch::Tensor t = torch::empty({static_cast<int64_t>(landmarks.size()), kLandmarkDim});
  float* out = t.data_ptr<float>();
  for (size_t i = 0; i < landmarks.size(); ++i) {
    const NormalizedLandmarks& m = *landmarks[i];
    const double iod = (m.row(36) - m.row(45)).norm();
    for (int k = 0; k < kNumLandmarks; ++k) {
      const float sd = static_cast<float>(scale * noise_iod[k] * iod / std::sqrt(2.0));
      out[i * kLandmarkDim + 2 * k] = sd;
      out[i * kLandmarkDim + 2 * k + 1] = sd;
    }
  }
  return t;
}

// Per-column mean and (floored) deviation of e's rows.
void StandardizationOf(const torch::Tensor& e, torch::Tensor* mean, torch::Tensor* sd) {
  *mean = e.mean(0);
  const torch::Tensor s = e.std(0, /*unbiased=*/false);
  const double floor = std::max(1e-8, kStdFloorFraction * s.mean().item<double>());
  *sd = s.clamp_min(floor);
}

// deg in [-range, range] -> [0, 1], clamped (a rare rig sample seen from an odd crop may
// exceed the range; failing the whole training for it would be worse than clamping).
double ToUnit(double deg, double range_deg, bool* clamped) {
  const double u = 0.5 * (deg / range_deg + 1.0);
  if (u < 0 || u > 1) *clamped = true;
  return std::clamp(u, 0.0, 1.0);
}
double FromUnit(float u, double range_deg) { return (2.0 * u - 1.0) * range_deg; }

// The examples' pose (normalised to [0, 1]) and jaw / expression controls as tensors;
// *clamped_count (may be null) counts the examples with an angle outside its range.
void LabelTensors(const std::vector<SyntheticExample>& examples, const RegressorOptions& options,
                  torch::Tensor* pose, torch::Tensor* jaw, torch::Tensor* expression,
                  int* clamped_count) {
  const int64_t n = static_cast<int64_t>(examples.size());
  *pose = torch::empty({n, kPoseDim});
  *jaw = torch::empty({n, kJawDim});
  *expression = torch::empty({n, kExpressionDim});
  for (int64_t i = 0; i < n; ++i) {
    const SyntheticExample& s = examples[i];
    float* p = pose->data_ptr<float>() + i * kPoseDim;
    bool clamped = false;
    p[0] = ToUnit(s.pitch_deg, options.pitch_range_deg, &clamped);
    p[1] = ToUnit(s.yaw_deg, options.yaw_range_deg, &clamped);
    p[2] = ToUnit(s.roll_deg, options.roll_range_deg, &clamped);
    if (clamped_count != nullptr) *clamped_count += clamped ? 1 : 0;
    for (int k = 0; k < kJawDim; ++k) {
      jaw->data_ptr<float>()[i * kJawDim + k] = s.weights[JawControls()[k]];
    }
    for (int k = 0; k < kExpressionDim; ++k) {
      expression->data_ptr<float>()[i * kExpressionDim + k] = s.weights[ExpressionControls()[k]];
    }
  }
}

}  // namespace

struct Regressor::Impl {
  std::unique_ptr<Networks> nets;
  TrainingReport report;
  int num_threads = 0;
};

Regressor::Regressor(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Regressor::~Regressor() = default;

absl::StatusOr<std::unique_ptr<Regressor>> Regressor::Train(
    const Embeddings& synthetic_embeddings, const std::vector<SyntheticExample>& synthetic,
    const Embeddings& real_embeddings, const std::vector<RealExample>& real,
    const RegressorOptions& options, const CancelToken* cancel, const ProgressFn& progress) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(
      CheckInputs(synthetic_embeddings, synthetic, real_embeddings, real, options.landmark_inputs));
  if (options.shared_statistics_columns > synthetic_embeddings.cols()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "Regressor::Train: shared_statistics_columns = ", options.shared_statistics_columns,
        " is more than the embedding's ", synthetic_embeddings.cols(), " columns"));
  }
  if (options.shared_columns_of_landmarks) {
    // Its shape, once, on the first synthetic rows (training calls it on every noised batch).
    const std::vector<NormalizedLandmarks> probe = {synthetic[0].landmarks};
    absl::StatusOr<Eigen::MatrixXf> v = options.shared_columns_of_landmarks(probe);
    if (!v.ok()) return v.status();
    if (v->rows() != 1 || v->cols() != options.shared_statistics_columns) {
      return absl::InvalidArgumentError(absl::StrCat(
          "Regressor::Train: shared_columns_of_landmarks gives ", v->rows(), "x", v->cols(),
          " for one landmark set, expected 1x", options.shared_statistics_columns));
    }
  }
  auto impl = std::make_unique<Impl>();
  impl->num_threads = options.num_threads;
  absl::StatusOr<TrainingReport> report = absl::InternalError("not run");
  int clamped_poses = 0, real_labelled = 0;
  const bool real_separately = options.standardize_real_separately && real.size() >= 2;
  RETURN_IF_ERROR(TorchCall("regressor training", [&] {
    SetTorchThreads(options.num_threads);
    TrainingTensors d;
    std::vector<const NormalizedLandmarks*> synthetic_m, real_m;
    for (const SyntheticExample& s : synthetic) synthetic_m.push_back(&s.landmarks);
    d.synthetic_m = LandmarkTensor(synthetic_m);
    for (const RealExample& r : real) real_m.push_back(&r.landmarks);
    d.real_m = LandmarkTensor(real_m);
    const int landmark_columns = options.landmark_inputs ? kLandmarkDim : 0;
    const int dim = static_cast<int>(synthetic_embeddings.cols()) + landmark_columns;
    {
      std::lock_guard<std::mutex> lock(InitMutex());
      torch::manual_seed(options.seed);
      impl->nets = std::make_unique<Networks>(options, dim);
    }
    Networks& nets = *impl->nets;
    torch::Tensor se = EmbeddingTensor(synthetic_embeddings);
    torch::Tensor re = real.empty() ? torch::empty({0, dim - landmark_columns})
                                    : EmbeddingTensor(real_embeddings);
    if (options.landmark_inputs) {
      se = torch::cat({se, d.synthetic_m}, 1);
      re = torch::cat({re, d.real_m}, 1);
    }
    StandardizationOf(se, &nets.embedding_mean, &nets.embedding_std);
    nets.real_embedding_mean = nets.embedding_mean;
    nets.real_embedding_std = nets.embedding_std;
    if (real_separately) {
      torch::Tensor real_sd;
      StandardizationOf(re, &nets.real_embedding_mean, &real_sd);
      // Never divide by less than the synthetic deviation: a clip that hardly moves (a still
      // face) varies by its noise alone, and scaling that up to unit variance made the
      // predictions jitter (docs/PERFORMANCE.md, session 13).
      nets.real_embedding_std = torch::maximum(real_sd, nets.embedding_std);
      if (const int shared = options.shared_statistics_columns; shared > 0) {
        const int64_t first = dim - landmark_columns - shared;
        nets.real_embedding_mean.narrow(0, first, shared)
            .copy_(nets.embedding_mean.narrow(0, first, shared));
        nets.real_embedding_std.narrow(0, first, shared)
            .copy_(nets.embedding_std.narrow(0, first, shared));
      }
      if (landmark_columns > 0) {
        // The landmarks are in the same units in both domains (the marker calibration makes
        // them the same points), and the clip's mean landmarks are its average expression:
        // standardising them away would hide it.
        const int64_t first = dim - landmark_columns;
        nets.real_embedding_mean.narrow(0, first, landmark_columns)
            .copy_(nets.embedding_mean.narrow(0, first, landmark_columns));
        nets.real_embedding_std.narrow(0, first, landmark_columns)
            .copy_(nets.embedding_std.narrow(0, first, landmark_columns));
      }
    }

    d.synthetic_e = nets.Standardize(se);
    if (!options.landmark_input_noise_iod.empty()) {
      // In standardised units: the landmark columns' deviations are the synthetic ones on
      // both domains.
      const torch::Tensor sd = nets.embedding_std.narrow(0, dim - kLandmarkDim, kLandmarkDim);
      d.synthetic_input_noise =
          LandmarkNoise(synthetic_m, options.landmark_input_noise_iod, 1.0).div(sd);
      if (options.real_landmark_input_noise_scale > 0 && !real.empty()) {
        d.real_input_noise = LandmarkNoise(real_m, options.landmark_input_noise_iod,
                                           options.real_landmark_input_noise_scale)
                                 .div(sd);
      }
    }
    LabelTensors(synthetic, options, &d.pose, &d.jaw, &d.expression, &clamped_poses);
    // Pseudo-labels (unlabelled rows: zeros, masked out).
    std::vector<SyntheticExample> real_labels(real.size());
    d.real_labelled = torch::zeros({static_cast<int64_t>(real.size())});
    for (size_t i = 0; i < real.size(); ++i) {
      SyntheticExample& l = real_labels[i];
      l.weights = Eigen::VectorXf::Zero(kNumControls);
      if (!real[i].labelled) continue;
      l.pitch_deg = real[i].pitch_deg;
      l.yaw_deg = real[i].yaw_deg;
      l.roll_deg = real[i].roll_deg;
      l.weights = real[i].weights;
      d.real_labelled.data_ptr<float>()[i] = 1.f;
      ++real_labelled;
    }
    LabelTensors(real_labels, options, &d.real_pose, &d.real_jaw, &d.real_expression, nullptr);
    std::vector<int64_t> neighbours;
    for (size_t i = 0; i + 1 < real.size(); ++i) {
      const int gap = real[i + 1].frame - real[i].frame;
      if (real[i].labelled && real[i + 1].labelled && real[i].frame >= 0 && gap >= 1 &&
          gap <= options.real_interpolation_max_gap) {
        neighbours.push_back(static_cast<int64_t>(i));
        neighbours.push_back(static_cast<int64_t>(i + 1));
      }
    }
    d.real_neighbours =
        torch::tensor(neighbours, torch::kLong).view({-1, 2});
    d.real_e = real.empty() ? re : nets.Standardize(re, /*real=*/true);
    report = RunStages(nets, d, cancel, progress);
    // Training only: what it captured need not outlive Train.
    nets.options.shared_columns_of_landmarks = nullptr;
    for (auto& p : nets.landmark->parameters()) p.requires_grad_(false);
    for (auto& p : nets.PoseJawExpressionParameters()) p.requires_grad_(false);
  }));
  if (!report.ok()) return report.status();
  impl->report = *report;
  impl->report.synthetic_poses_clamped = clamped_poses;
  impl->report.real_labelled = real_labelled;
  impl->report.real_standardized_separately = real_separately;
  return std::unique_ptr<Regressor>(new Regressor(std::move(impl)));
}

absl::StatusOr<std::unique_ptr<Regressor>> Regressor::FromBytes(const std::string& bytes,
                                                                int num_threads) {
  if (num_threads < 0) return absl::InvalidArgumentError("num_threads must be >= 0");
  torch::serialize::InputArchive ar;
  try {
    ar.load_from(bytes.data(), bytes.size());
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(
        "regressor model (", bytes.size(), " bytes) is not a torch archive: ", e.what()));
  }
  auto impl = std::make_unique<Impl>();
  impl->num_threads = num_threads;
  absl::Status loaded = absl::OkStatus();
  absl::Status call = TorchCall("loading the regressor", [&] {
    SetTorchThreads(num_threads);
    absl::StatusOr<std::unique_ptr<Networks>> nets = LoadNetworks(ar);
    if (!nets.ok()) {
      loaded = nets.status();
      return;
    }
    impl->nets = *std::move(nets);
    impl->nets->options.num_threads = num_threads;
    for (auto& p : impl->nets->landmark->parameters()) p.requires_grad_(false);
    for (auto& p : impl->nets->PoseJawExpressionParameters()) p.requires_grad_(false);
  });
  RETURN_IF_ERROR(loaded);
  // A torch archive of another shape surfaces here as a torch exception: still bad bytes.
  if (!call.ok()) return absl::InvalidArgumentError(call.message());
  return std::unique_ptr<Regressor>(new Regressor(std::move(impl)));
}

absl::StatusOr<std::string> Regressor::ToBytes() const {
  std::string bytes;
  RETURN_IF_ERROR(TorchCall("saving the regressor", [&] {
    torch::serialize::OutputArchive ar;
    impl_->nets->Save(ar);
    bytes = ArchiveToBytes(ar);
  }));
  return bytes;
}

int Regressor::embedding_dim() const {
  return impl_->nets->input_dim - impl_->nets->LandmarkColumns();
}
bool Regressor::reads_landmarks() const { return impl_->nets->options.landmark_inputs; }
const RegressorOptions& Regressor::options() const { return impl_->nets->options; }
const TrainingReport& Regressor::report() const { return impl_->report; }

absl::StatusOr<std::vector<Prediction>> Regressor::Predict(const Embeddings& embeddings,
                                                           Domain domain) const {
  return Predict(embeddings, {}, domain);
}

absl::StatusOr<std::vector<Prediction>> Regressor::Predict(
    const Embeddings& embeddings, const std::vector<NormalizedLandmarks>& landmarks,
    Domain domain) const {
  Networks& nets = *impl_->nets;
  if (embeddings.cols() != embedding_dim()) {
    return absl::InvalidArgumentError(absl::StrCat("embeddings have ", embeddings.cols(),
                                                   " columns, the regressor's embedding_dim is ",
                                                   embedding_dim()));
  }
  if (!embeddings.allFinite()) {
    return absl::InvalidArgumentError("embeddings contain NaN or infinite values");
  }
  // The MLPs' input rows: the embeddings, then the landmarks when the regressor reads them.
  Embeddings with_landmarks;
  if (reads_landmarks()) {
    if (landmarks.size() != static_cast<size_t>(embeddings.rows())) {
      return absl::InvalidArgumentError(absl::StrCat(
          "this regressor reads each frame's landmarks (RegressorOptions::landmark_inputs): ",
          landmarks.size(), " landmark sets for ", embeddings.rows(), " embeddings"));
    }
    with_landmarks.resize(embeddings.rows(), nets.input_dim);
    with_landmarks.leftCols(embeddings.cols()) = embeddings;
    for (size_t i = 0; i < landmarks.size(); ++i) {
      if (!landmarks[i].allFinite()) {
        return absl::InvalidArgumentError(
            absl::StrCat("landmarks[", i, "] contains NaN or infinite values"));
      }
      with_landmarks.row(i).tail(kLandmarkDim) =
          Eigen::Map<const Eigen::RowVectorXf>(landmarks[i].data(), kLandmarkDim);
    }
  }
  const Embeddings& input = reads_landmarks() ? with_landmarks : embeddings;
  std::vector<Prediction> out(static_cast<size_t>(embeddings.rows()));
  const RegressorOptions& o = nets.options;
  RETURN_IF_ERROR(TorchCall("regressor inference", [&] {
    SetTorchThreads(impl_->num_threads);
    // No autograd bookkeeping at all (cheaper than NoGradGuard per op); the modules are only
    // read, so concurrent calls share them safely.
    c10::InferenceMode inference;
    const int64_t rows = input.rows(), dim = input.cols();
    for (int64_t b = 0; b < rows; b += kPredictChunk) {
      const int64_t n = std::min(kPredictChunk, rows - b);
      const torch::Tensor e = nets.Standardize(
          torch::from_blob(const_cast<float*>(input.data() + b * dim), {n, dim},
                           torch::kFloat),
          domain == Domain::kReal);
      const torch::Tensor p = nets.Pose(e);
      const torch::Tensor j = nets.Jaw(e, p);
      const torch::Tensor w = nets.Expression(e, p, j);
      const torch::Tensor l = nets.Landmarks(p, j, w).contiguous();
      const torch::Tensor pc = p.contiguous(), jc = j.contiguous(), wc = w.contiguous();
      const float* pp = pc.data_ptr<float>();
      const float* jp = jc.data_ptr<float>();
      const float* wp = wc.data_ptr<float>();
      const float* lp = l.data_ptr<float>();
      for (int64_t i = 0; i < n; ++i) {
        Prediction& r = out[b + i];
        r.pitch_deg = FromUnit(pp[i * kPoseDim + 0], o.pitch_range_deg);
        r.yaw_deg = FromUnit(pp[i * kPoseDim + 1], o.yaw_range_deg);
        r.roll_deg = FromUnit(pp[i * kPoseDim + 2], o.roll_range_deg);
        r.weights.resize(kNumControls);
        // Clamped: with a weight_output_margin the outputs span [-m, 1 + m].
        for (int k = 0; k < kJawDim; ++k) {
          r.weights[JawControls()[k]] = std::clamp(jp[i * kJawDim + k], 0.f, 1.f);
        }
        for (int k = 0; k < kExpressionDim; ++k) {
          r.weights[ExpressionControls()[k]] = std::clamp(wp[i * kExpressionDim + k], 0.f, 1.f);
        }
        std::copy(lp + i * kLandmarkDim, lp + (i + 1) * kLandmarkDim, r.landmarks.data());
      }
    }
  }));
  return out;
}

absl::StatusOr<LabelErrors> CompareToLabels(const std::vector<Prediction>& predictions,
                                            const std::vector<SyntheticExample>& labels) {
  if (predictions.size() != labels.size() || labels.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("CompareToLabels: ", predictions.size(),
                                                   " predictions for ", labels.size(), " labels"));
  }
  const int jaw_open = JawControls()[3];
  LabelErrors e;
  e.samples = static_cast<int>(labels.size());
  for (size_t i = 0; i < labels.size(); ++i) {
    const Prediction& p = predictions[i];
    const SyntheticExample& l = labels[i];
    if (p.weights.size() != kNumControls || l.weights.size() != kNumControls) {
      return absl::InvalidArgumentError(absl::StrCat("CompareToLabels: sample ", i, " has ",
                                                     p.weights.size(), " / ", l.weights.size(),
                                                     " weights, expected ", kNumControls));
    }
    e.pose_mae_deg += (std::abs(p.pitch_deg - l.pitch_deg) + std::abs(p.yaw_deg - l.yaw_deg) +
                       std::abs(p.roll_deg - l.roll_deg)) / 3;
    e.jaw_open_mae += std::abs(p.weights[jaw_open] - l.weights[jaw_open]);
    e.weights_rmse += std::sqrt((p.weights - l.weights).squaredNorm() / kNumControls);
  }
  e.pose_mae_deg /= e.samples;
  e.jaw_open_mae /= e.samples;
  e.weights_rmse /= e.samples;
  return e;
}

}  // namespace avatar::regress

// Stages 1-3 of METHOD.md §9. Norm of the supervised terms L_P, L_J, L_W: squared Euclidean
// norm per sample (summed over the outputs, like the hinge sums over the landmarks), mean
// over the batch (why, and what mean L1 did: README.md "Losses"). Landmark hinge:
// per-landmark Euclidean distance in normalised units, summed over the 68 landmarks, averaged
// over the batch.
#include "common/regress/train.h"

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>
#include <chrono>
#include <stdexcept>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"

namespace avatar::regress {
namespace {

using Clock = std::chrono::steady_clock;
constexpr int kReportWindow = 100;   // steps averaged into TrainingReport
constexpr int kProgressEvery = 10;   // steps between progress callbacks
constexpr int64_t kChunk = 4096;     // rows per forward when precomputing stage-2 inputs

double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// ||pred - target||^2 per row, mean over rows.
torch::Tensor MeanSquared(const torch::Tensor& pred, const torch::Tensor& target) {
  return (pred - target).pow(2).sum(1).mean();
}

// sum_k max(0, ||pred_k - m_k|| - delta), mean over the batch. The epsilon keeps the sqrt's
// gradient finite at a zero error (such terms are under delta and contribute none anyway).
torch::Tensor Hinge(const torch::Tensor& pred, const torch::Tensor& m, double delta) {
  const torch::Tensor d = (pred - m).view({-1, kNumLandmarks, 2});
  const torch::Tensor dist = (d.pow(2).sum(-1) + 1e-12).sqrt();
  return torch::relu(dist - delta).sum(1).mean();
}

// Mean of the last kReportWindow values.
class Tail {
 public:
  void Add(double v) { values_.push_back(v); }
  double Mean() const {
    if (values_.empty()) return 0;
    const size_t n = std::min<size_t>(kReportWindow, values_.size());
    double s = 0;
    for (size_t i = values_.size() - n; i < values_.size(); ++i) s += values_[i];
    return s / n;
  }

 private:
  std::vector<double> values_;
};

struct Supervised {
  torch::Tensor pose, jaw, expression;  // L_P, L_J, L_W
  torch::Tensor p_hat, j_hat, w_hat;    // P(e), J(e, P(e)), W(e, P(e), J(e, P(e)))
};

// L_P, L_J, L_W of one synthetic batch. The predicted and ground-truth conditioning paths
// of J and W run as one batch of 2n rows (no batch statistics anywhere, so this is exact).
Supervised SupervisedLosses(Networks& nets, const torch::Tensor& e, const torch::Tensor& p,
                            const torch::Tensor& wj, const torch::Tensor& wc) {
  const int64_t n = e.size(0);
  Supervised s;
  s.p_hat = nets.Pose(e);
  const torch::Tensor e2 = torch::cat({e, e});
  const torch::Tensor p2 = torch::cat({s.p_hat, p});
  const torch::Tensor j2 = nets.Jaw(e2, p2);
  s.j_hat = j2.narrow(0, 0, n);
  const torch::Tensor w2 = nets.Expression(e2, p2, torch::cat({s.j_hat, wj}));
  s.w_hat = w2.narrow(0, 0, n);
  s.pose = MeanSquared(s.p_hat, p);
  s.jaw = MeanSquared(s.j_hat, wj) + MeanSquared(j2.narrow(0, n, n), wj);
  s.expression = MeanSquared(s.w_hat, wc) + MeanSquared(w2.narrow(0, n, n), wc);
  return s;
}

class Runner {
 public:
  Runner(Networks& nets, const TrainingTensors& data, const CancelToken* cancel,
         const ProgressFn& progress)
      : nets_(nets),
        d_(data),
        o_(nets.options),
        cancel_(cancel),
        progress_(progress),
        gen_(at::detail::createCPUGenerator(o_.seed * 0x9E3779B97F4A7C15ULL + 7)),
        total_steps_(o_.stage1_steps + o_.stage2_steps + o_.stage3_steps) {}

  absl::StatusOr<TrainingReport> Run() {
    const Clock::time_point t0 = Clock::now();
    TrainingReport r;
    Clock::time_point ts = Clock::now();
    if (absl::Status s = Stage1(r); !s.ok()) return s;
    r.stage1_seconds = Seconds(ts);
    ts = Clock::now();
    if (absl::Status s = Stage2(r); !s.ok()) return s;
    r.stage2_seconds = Seconds(ts);
    ts = Clock::now();
    if (absl::Status s = Stage3(r); !s.ok()) return s;
    r.stage3_seconds = Seconds(ts);
    r.seconds = Seconds(t0);
    if (progress_) progress_(1.0, "regressor training done");
    return r;
  }

 private:
  torch::Tensor Sample(int64_t rows) {
    return torch::randint(0, rows, {o_.batch_size}, gen_,
                          torch::TensorOptions().dtype(torch::kLong));
  }

  // Rows i of e; with a noise tensor (TrainingTensors::synthetic_input_noise), fresh noise
  // of its deviations on the landmark columns.
  torch::Tensor Rows(const torch::Tensor& e, const torch::Tensor& noise, const torch::Tensor& i) {
    torch::Tensor rows = e.index_select(0, i);
    if (noise.defined()) AddLandmarkNoise(rows, noise.index_select(0, i));
    return rows;
  }
  // Noise of deviations sd on the landmark columns of rows, then the shared columns
  // recomputed from the noised landmarks (RegressorOptions::shared_columns_of_landmarks).
  void AddLandmarkNoise(torch::Tensor& rows, const torch::Tensor& sd) {
    rows.narrow(1, rows.size(1) - kLandmarkDim, kLandmarkDim)
        .add_(torch::randn(sd.sizes(), gen_, sd.options()) * sd);
    if (o_.shared_columns_of_landmarks) RecomputeSharedColumns(rows);
  }
  // Both the landmark and the shared columns are standardised by the synthetic statistics
  // on either domain. A failing or misshapen callback throws (Train reports it as INTERNAL;
  // Train has checked its shape on the synthetic set first).
  void RecomputeSharedColumns(torch::Tensor& rows) {
    const int64_t d = rows.size(1), n = rows.size(0), s = o_.shared_statistics_columns;
    const int64_t lm = d - kLandmarkDim, first = lm - s;
    const torch::Tensor& mean = nets_.embedding_mean;
    const torch::Tensor& sd = nets_.embedding_std;
    const torch::Tensor m = (rows.narrow(1, lm, kLandmarkDim) * sd.narrow(0, lm, kLandmarkDim) +
                             mean.narrow(0, lm, kLandmarkDim))
                                .contiguous();
    std::vector<NormalizedLandmarks> landmarks(static_cast<size_t>(n));
    const float* mp = m.data_ptr<float>();
    for (int64_t k = 0; k < n; ++k) {
      std::copy(mp + k * kLandmarkDim, mp + (k + 1) * kLandmarkDim, landmarks[k].data());
    }
    absl::StatusOr<Eigen::MatrixXf> v = o_.shared_columns_of_landmarks(landmarks);
    if (!v.ok()) throw std::runtime_error(v.status().ToString());
    if (v->rows() != n || v->cols() != s) {
      throw std::runtime_error(absl::StrFormat("shared_columns_of_landmarks gave %dx%d for %dx%d",
                                               v->rows(), v->cols(), n, s));
    }
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> row_major = *v;
    const torch::Tensor t = torch::from_blob(row_major.data(), {n, s}, torch::kFloat);
    rows.narrow(1, first, s).copy_((t - mean.narrow(0, first, s)) / sd.narrow(0, first, s));
  }

  // Real rows i for stage 3: Rows() with the real landmark noise, and the embedding
  // columns' noise (RegressorOptions::real_embedding_noise).
  torch::Tensor RealRows(const torch::Tensor& i) {
    torch::Tensor rows = Rows(d_.real_e, d_.real_input_noise, i);
    AddEmbeddingNoise(rows);
    return rows;
  }
  void AddEmbeddingNoise(torch::Tensor& rows) {
    if (o_.real_embedding_noise <= 0) return;
    // Not the columns in the same units on both domains (shared_statistics_columns), which,
    // like the landmark columns, are no part of the domain gap.
    const int64_t cols = rows.size(1) - nets_.LandmarkColumns() - o_.shared_statistics_columns;
    if (cols <= 0) return;
    rows.narrow(1, 0, cols).add_(
        torch::randn({rows.size(0), cols}, gen_, rows.options()) * o_.real_embedding_noise);
  }

  // A stage-3 real batch: sampled rows, then (real_interpolation_fraction of the batch)
  // blends of neighbouring labelled frames, each pair by one uniform factor t.
  struct RealBatch {
    torch::Tensor e, m, pose, jaw, expression, labelled;
  };
  RealBatch SampleReal() {
    const int64_t pairs = d_.real_neighbours.defined() ? d_.real_neighbours.size(0) : 0;
    const int64_t blended =
        pairs == 0 ? 0
                   : std::min<int64_t>(o_.batch_size,
                                       std::llround(o_.real_interpolation_fraction * o_.batch_size));
    RealBatch b;
    const torch::Tensor k = torch::randint(0, d_.real_e.size(0), {o_.batch_size - blended}, gen_,
                                           torch::TensorOptions().dtype(torch::kLong));
    b.e = RealRows(k);
    b.m = d_.real_m.index_select(0, k);
    b.pose = d_.real_pose.index_select(0, k);
    b.jaw = d_.real_jaw.index_select(0, k);
    b.expression = d_.real_expression.index_select(0, k);
    b.labelled = d_.real_labelled.index_select(0, k);
    if (blended == 0) return b;
    const torch::Tensor pick = d_.real_neighbours.index_select(
        0, torch::randint(0, pairs, {blended}, gen_, torch::TensorOptions().dtype(torch::kLong)));
    const torch::Tensor a = pick.select(1, 0).contiguous(), c = pick.select(1, 1).contiguous();
    const torch::Tensor t = torch::rand({blended, 1}, gen_, d_.real_e.options());
    auto blend = [&](const torch::Tensor& x) {
      return x.index_select(0, a) * (1 - t) + x.index_select(0, c) * t;
    };
    // The landmark noise of the first frame of each pair (the two are neighbours).
    torch::Tensor e = blend(d_.real_e);
    if (d_.real_input_noise.defined()) AddLandmarkNoise(e, d_.real_input_noise.index_select(0, a));
    AddEmbeddingNoise(e);
    b.e = torch::cat({b.e, e});
    b.m = torch::cat({b.m, blend(d_.real_m)});
    b.pose = torch::cat({b.pose, blend(d_.real_pose)});
    b.jaw = torch::cat({b.jaw, blend(d_.real_jaw)});
    b.expression = torch::cat({b.expression, blend(d_.real_expression)});
    b.labelled = torch::cat({b.labelled, torch::ones({blended}, b.labelled.options())});
    return b;
  }

  // L_P, L_J, L_W of the synthetic rows i.
  Supervised SupervisedBatch(const torch::Tensor& i) {
    return SupervisedLosses(nets_, Rows(d_.synthetic_e, d_.synthetic_input_noise, i),
                            d_.pose.index_select(0, i), d_.jaw.index_select(0, i),
                            d_.expression.index_select(0, i));
  }

  // Cancellation and progress before each step.
  absl::Status Tick(int stage, int step, int stage_steps, double last_loss) {
    if (cancel_ != nullptr && cancel_->cancelled()) {
      return absl::CancelledError(absl::StrFormat(
          "regressor training cancelled at stage %d step %d/%d", stage, step, stage_steps));
    }
    if (progress_ && (step % kProgressEvery == 0)) {
      progress_(static_cast<double>(done_) / total_steps_,
                absl::StrFormat("regressor stage %d/3 step %d/%d loss %.5g", stage, step,
                                stage_steps, last_loss));
    }
    ++done_;
    return absl::OkStatus();
  }

  absl::Status Stage1(TrainingReport& r) {
    torch::optim::Adam adam(nets_.PoseJawExpressionParameters(),
                            torch::optim::AdamOptions(o_.learning_rate));
    Tail pose, jaw, expr;
    double last = 0;
    for (int step = 0; step < o_.stage1_steps; ++step) {
      if (absl::Status s = Tick(1, step, o_.stage1_steps, last); !s.ok()) return s;
      const torch::Tensor i = Sample(d_.synthetic_e.size(0));
      const Supervised sup = SupervisedBatch(i);
      const torch::Tensor loss = sup.pose + sup.jaw + sup.expression;
      adam.zero_grad();
      loss.backward();
      adam.step();
      pose.Add(sup.pose.item<double>());
      jaw.Add(sup.jaw.item<double>());
      expr.Add(sup.expression.item<double>());
      last = loss.item<double>();
    }
    r.stage1_pose = pose.Mean();
    r.stage1_jaw = jaw.Mean();
    r.stage1_expression = expr.Mean();
    return absl::OkStatus();
  }

  absl::Status Stage2(TrainingReport& r) {
    // P, J, W are frozen in this stage, so their outputs on the synthetic set are fixed:
    // compute them once instead of every step.
    torch::Tensor predicted;  // [N, 55] = P ++ J ++ W
    {
      torch::NoGradGuard no_grad;
      std::vector<torch::Tensor> parts;
      const int64_t n = d_.synthetic_e.size(0);
      for (int64_t b = 0; b < n; b += kChunk) {
        const torch::Tensor e = d_.synthetic_e.narrow(0, b, std::min(kChunk, n - b));
        const torch::Tensor p = nets_.Pose(e);
        const torch::Tensor j = nets_.Jaw(e, p);
        parts.push_back(torch::cat({p, j, nets_.Expression(e, p, j)}, 1));
      }
      predicted = torch::cat(parts);
    }
    const torch::Tensor truth = torch::cat({d_.pose, d_.jaw, d_.expression}, 1);
    torch::optim::Adam adam(nets_.landmark->parameters(),
                            torch::optim::AdamOptions(o_.learning_rate));
    Tail hinge;
    double last = 0;
    for (int step = 0; step < o_.stage2_steps; ++step) {
      if (absl::Status s = Tick(2, step, o_.stage2_steps, last); !s.ok()) return s;
      const torch::Tensor i = Sample(d_.synthetic_e.size(0));
      const torch::Tensor m = d_.synthetic_m.index_select(0, i);
      const torch::Tensor out = nets_.landmark->forward(
          torch::cat({predicted.index_select(0, i), truth.index_select(0, i)}));
      const int64_t n = i.size(0);
      const torch::Tensor loss = Hinge(out.narrow(0, 0, n), m, o_.landmark_delta) +
                                 Hinge(out.narrow(0, n, n), m, o_.landmark_delta);
      adam.zero_grad();
      loss.backward();
      adam.step();
      last = loss.item<double>();
      hinge.Add(last);
    }
    r.stage2_landmark_hinge = hinge.Mean();
    return absl::OkStatus();
  }

  absl::Status Stage3(TrainingReport& r) {
    if (o_.stage3_steps == 0) return absl::OkStatus();
    for (auto& p : nets_.landmark->parameters()) p.requires_grad_(false);  // L is frozen
    torch::optim::Adam adam(
        nets_.PoseJawExpressionParameters(),
        torch::optim::AdamOptions(o_.learning_rate * o_.stage3_learning_rate_scale));
    const bool has_real = d_.real_e.defined() && d_.real_e.size(0) > 0;
    const bool use_labels = has_real && o_.real_label_weight > 0 &&
                            d_.real_labelled.defined() && d_.real_labelled.sum().item<float>() > 0;
    Tail pose, jaw, expr, syn_hinge, real_hinge, real_label;
    double last = 0;
    for (int step = 0; step < o_.stage3_steps; ++step) {
      if (absl::Status s = Tick(3, step, o_.stage3_steps, last); !s.ok()) return s;
      const torch::Tensor i = Sample(d_.synthetic_e.size(0));
      const Supervised sup = SupervisedBatch(i);
      const torch::Tensor hs =
          Hinge(nets_.Landmarks(sup.p_hat, sup.j_hat, sup.w_hat),
                d_.synthetic_m.index_select(0, i), o_.landmark_delta);
      torch::Tensor loss = sup.pose + sup.jaw + sup.expression + hs;
      if (has_real) {
        const RealBatch b = SampleReal();
        const torch::Tensor p = nets_.Pose(b.e);
        const torch::Tensor j = nets_.Jaw(b.e, p);
        const torch::Tensor w = nets_.Expression(b.e, p, j);
        const torch::Tensor hr = Hinge(nets_.Landmarks(p, j, w), b.m, o_.landmark_delta);
        loss = loss + o_.real_landmark_weight * hr;
        real_hinge.Add(hr.item<double>());
        if (use_labels) {
          // L_P + L_J + L_W per row, masked to the labelled rows of the batch.
          const torch::Tensor& mask = b.labelled;
          const torch::Tensor per_row = (p - b.pose).pow(2).sum(1) +
                                        (j - b.jaw).pow(2).sum(1) +
                                        (w - b.expression).pow(2).sum(1);
          const torch::Tensor count = mask.sum();
          if (count.item<float>() > 0) {
            const torch::Tensor lr = (per_row * mask).sum() / count;
            loss = loss + o_.real_label_weight * lr;
            real_label.Add(lr.item<double>());
          }
        }
      }
      adam.zero_grad();
      loss.backward();
      adam.step();
      pose.Add(sup.pose.item<double>());
      jaw.Add(sup.jaw.item<double>());
      expr.Add(sup.expression.item<double>());
      syn_hinge.Add(hs.item<double>());
      last = loss.item<double>();
    }
    r.stage3_pose = pose.Mean();
    r.stage3_jaw = jaw.Mean();
    r.stage3_expression = expr.Mean();
    r.stage3_synthetic_hinge = syn_hinge.Mean();
    r.stage3_real_hinge = real_hinge.Mean();
    r.stage3_real_label = real_label.Mean();
    return absl::OkStatus();
  }

  Networks& nets_;
  const TrainingTensors& d_;
  const RegressorOptions& o_;
  const CancelToken* cancel_;
  const ProgressFn& progress_;
  at::Generator gen_;
  const int total_steps_;
  int done_ = 0;
};

}  // namespace

absl::StatusOr<TrainingReport> RunStages(Networks& nets, const TrainingTensors& data,
                                         const CancelToken* cancel, const ProgressFn& progress) {
  return Runner(nets, data, cancel, progress).Run();
}

}  // namespace avatar::regress

#include "services/motion/landmark_label_model.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <optional>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/motion/performance.h"
#include "common/render/thread_pool.h"
#include "common/util/status_macros.h"
#include "services/motion/head_calibration.h"
#include "services/motion/motion_head.h"
#include "services/motion/regress_data.h"

namespace avatar {
namespace {

constexpr int kCropPx = 64;  // the detector's crop; normalised landmarks do not depend on it
constexpr double kProbeDistanceM = 0.6;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace

absl::Status LandmarkLabelModelOptions::Validate() const {
  if (renders < 100) return absl::InvalidArgumentError("LandmarkLabelModelOptions.renders must be >= 100");
  RETURN_IF_ERROR(
      ValidateKnownFrameSampler("LandmarkLabelModelOptions", yaw_max_deg, jaw_open_fraction));
  if (!(input_noise >= 0 && input_noise <= 10)) {
    return absl::InvalidArgumentError("LandmarkLabelModelOptions.input_noise must be in [0, 10]");
  }
  if (steps < 1) return absl::InvalidArgumentError("LandmarkLabelModelOptions.steps must be >= 1");
  if (ensemble < 1 || ensemble > 16) {
    return absl::InvalidArgumentError("LandmarkLabelModelOptions.ensemble must be in [1, 16]");
  }
  if (threads < 0) return absl::InvalidArgumentError("LandmarkLabelModelOptions.threads must be >= 0");
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<LandmarkLabelModel>> LandmarkLabelModel::Train(
    const head::HeadMesh& mesh, const rig::Rig& rig, const render::Texture& texture,
    const LabelModelView& view, const std::vector<double>& noise_iod,
    const LandmarkLabelModelOptions& options, const CancelToken* cancel,
    const std::function<void(const std::string&)>& progress,
    LandmarkLabelModelReport* report) {
  RETURN_IF_ERROR(options.Validate());
  if (view.width < 64 || view.height < 64 || !(view.fov_x_deg > 1 && view.fov_x_deg < 179) ||
      !std::isfinite(view.face_iod_px)) {
    return absl::InvalidArgumentError("LabelModelView: frames >= 64x64, fov in (1, 179)");
  }
  if (options.input_noise > 0 && noise_iod.size() != head::kNumLandmarks68) {
    return absl::InvalidArgumentError(absl::StrCat(
        "input_noise needs the detector's error for the 68 landmarks, got ", noise_iod.size()));
  }
  if (rig.num_vertices() != mesh.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrCat("rig (", rig.num_vertices(),
                                                   " vertices) does not match the mesh (",
                                                   mesh.num_vertices(), ")"));
  }
  const auto start = std::chrono::steady_clock::now();
  ASSIGN_OR_RETURN(std::vector<motion::FrameSolve> known,
                   RandomKnownFrames(options.renders, options.seed, options.yaw_max_deg,
                                     options.jaw_open_fraction));
  const int n = static_cast<int>(known.size());
  int threads = options.threads > 0 ? options.threads
                                    : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::clamp(threads, 1, n);
  std::vector<std::unique_ptr<TexturedHeadDetector>> detectors;
  for (int t = 0; t < threads; ++t) {  // one shape predictor, loaded once
    ASSIGN_OR_RETURN(auto d, TexturedHeadDetector::Create(
                                 mesh, texture, t == 0 ? nullptr : detectors[0]->model()));
    detectors.push_back(std::move(d));
  }

  // The distance at which the neutral frontal head shows the clip's face size.
  double distance = kProbeDistanceM;
  if (view.face_iod_px > 0) {
    motion::FrameSolve probe;
    probe.translation_m = Eigen::Vector3d(0, 0, -kProbeDistanceM);
    Eigen::Matrix3Xf positions;
    RETURN_IF_ERROR(rig::EvaluateRig(rig, Eigen::VectorXf::Zero(motion::kNumWeights), &positions));
    ASSIGN_OR_RETURN(std::optional<TexturedHeadDetector::Detection> d,
                     detectors[0]->Detect(positions, render::Camera::FromFov(
                                                         view.width, view.height, view.fov_x_deg,
                                                         CameraFromPose(probe))));
    if (d.has_value()) {
      const double iod = (d->landmarks[36] - d->landmarks[45]).norm();
      distance = std::clamp(kProbeDistanceM * iod / view.face_iod_px, 0.15, 5.0);
    }
  }

  std::vector<std::optional<regress::SyntheticExample>> rows(n);
  std::vector<absl::Status> errors(threads);
  std::atomic<int> done{0};
  absl::Mutex mu;  // serialises the progress callback
  // Chunk t renders samples t, t + threads, ... with detector t.
  const auto work = [&](int t) {
    Eigen::Matrix3Xf positions;
    Eigen::VectorXf w(motion::kNumWeights);
    for (int i = t; i < n; i += threads) {
      motion::FrameSolve f = known[i];
      f.translation_m = Eigen::Vector3d(0, 0, -distance);
      for (int k = 0; k < motion::kNumWeights; ++k) w[k] = f.weights[k];
      absl::Status st = cancel != nullptr ? cancel->Check() : absl::OkStatus();
      if (st.ok()) st = rig::EvaluateRig(rig, w, &positions);
      if (st.ok()) {
        const Eigen::Isometry3d cam_from_head = CameraFromPose(f);
        auto d = detectors[t]->Detect(positions, render::Camera::FromFov(
                                                     view.width, view.height, view.fov_x_deg,
                                                     cam_from_head));
        if (!d.ok()) {
          st = d.status();
        } else if (d->has_value()) {
          regress::SyntheticExample ex;
          CropPose(cam_from_head.linear(), (*d)->image_from_crop, &ex.pitch_deg, &ex.yaw_deg,
                   &ex.roll_deg);
          ex.weights = w;
          ex.landmarks = CropLandmarks((*d)->landmarks, (*d)->image_from_crop, kCropPx);
          rows[i] = std::move(ex);
        }
      }
      if (!st.ok()) {
        errors[t] = st;
        return;
      }
      if (const int k = ++done; progress && k % 100 == 0) {
        absl::MutexLock lock(&mu);
        progress(absl::StrCat("label model: ", k, " of ", n, " renders detected"));
      }
    }
  };
  render::ThreadPool(threads).ParallelFor(threads, work);
  for (const absl::Status& st : errors) RETURN_IF_ERROR(st);

  std::vector<regress::SyntheticExample> synthetic;
  for (std::optional<regress::SyntheticExample>& r : rows) {
    if (r.has_value()) synthetic.push_back(*std::move(r));
  }
  LandmarkLabelModelReport rep;
  rep.renders = n;
  rep.detected = static_cast<int>(synthetic.size());
  rep.distance_m = distance;
  rep.render_seconds = Seconds(start);
  if (report != nullptr) *report = rep;
  if (synthetic.size() < 100) {
    return absl::FailedPreconditionError(absl::StrCat(
        "dlib found the face in only ", synthetic.size(), " of ", n,
        " renders of the head (the label model needs 100): its texture may not show a face"));
  }

  regress::RegressorOptions ro;
  ro.landmark_inputs = true;
  ro.weight_output_margin = 0.1;
  ro.stage1_steps = options.steps;
  ro.stage2_steps = 1;  // L is not used
  ro.stage3_steps = 0;
  ro.num_threads = options.threads;
  if (options.input_noise > 0) {
    for (double v : noise_iod) ro.landmark_input_noise_iod.push_back(std::min(1.0, options.input_noise * v));
  }
  const auto train_start = std::chrono::steady_clock::now();
  // The ensemble's models train in parallel, one torch thread each: their networks are small
  // (batch 64), so a second intra-op thread adds little, and inside the server the three
  // took 121-144 s one after the other on two threads, 41 s this way (docs/PERFORMANCE.md,
  // session 23).
  const int train_workers = std::min(threads, options.ensemble);
  std::vector<std::unique_ptr<regress::Regressor>> models(options.ensemble);
  std::vector<absl::Status> train_errors(options.ensemble);
  std::atomic<int> trained{0};
  render::ThreadPool(train_workers).ParallelFor(options.ensemble, [&](int m) {
    regress::RegressorOptions mo = ro;
    mo.seed = options.seed + m;
    if (train_workers > 1) mo.num_threads = 1;
    absl::StatusOr<std::unique_ptr<regress::Regressor>> model = regress::Regressor::Train(
        regress::Embeddings(static_cast<int>(synthetic.size()), 0), synthetic,
        regress::Embeddings(0, 0), {}, mo, cancel);
    if (!model.ok()) {
      train_errors[m] = model.status();
      return;
    }
    models[m] = *std::move(model);
    if (const int k = ++trained; progress) {
      absl::MutexLock lock(&mu);
      progress(absl::StrCat("label model: ", k, " of ", options.ensemble, " models trained"));
    }
  });
  for (const absl::Status& st : train_errors) RETURN_IF_ERROR(st);
  rep.training_seconds = Seconds(train_start);
  if (report != nullptr) *report = rep;
  return std::unique_ptr<LandmarkLabelModel>(new LandmarkLabelModel(std::move(models)));
}

absl::StatusOr<Eigen::VectorXf> LandmarkLabelModel::Weights(
    const regress::NormalizedLandmarks& landmarks) const {
  ASSIGN_OR_RETURN(Eigen::MatrixXf w, Weights(std::vector<regress::NormalizedLandmarks>{landmarks}));
  return Eigen::VectorXf(w.row(0).transpose());
}

absl::StatusOr<Eigen::MatrixXf> LandmarkLabelModel::Weights(
    const std::vector<regress::NormalizedLandmarks>& landmarks) const {
  const int n = static_cast<int>(landmarks.size());
  Eigen::MatrixXf sum = Eigen::MatrixXf::Zero(n, motion::kNumWeights);
  for (const std::unique_ptr<regress::Regressor>& m : models_) {
    ASSIGN_OR_RETURN(std::vector<regress::Prediction> p,
                     m->Predict(regress::Embeddings(n, 0), landmarks,
                                regress::Regressor::Domain::kSynthetic));
    for (int i = 0; i < n; ++i) sum.row(i) += p[i].weights.transpose();
  }
  return Eigen::MatrixXf(sum / static_cast<float>(models_.size()));
}

namespace {
constexpr char kLabelModelMagic[] = "avatar.label_model/1\n";
}  // namespace

absl::StatusOr<std::string> LandmarkLabelModel::ToBytes() const {
  std::string out = absl::StrCat(kLabelModelMagic, models_.size(), "\n");
  for (const std::unique_ptr<regress::Regressor>& m : models_) {
    ASSIGN_OR_RETURN(std::string bytes, m->ToBytes());
    absl::StrAppend(&out, bytes.size(), "\n", bytes);
  }
  return out;
}

absl::StatusOr<std::unique_ptr<LandmarkLabelModel>> LandmarkLabelModel::FromBytes(
    const std::string& bytes, int num_threads) {
  auto bad = [&](const std::string& why) {
    return absl::InvalidArgumentError(
        absl::StrCat("label model (", bytes.size(), " bytes) is not readable: ", why));
  };
  const std::string magic = kLabelModelMagic;
  if (bytes.compare(0, magic.size(), magic) != 0) return bad("no 'avatar.label_model/1' header");
  size_t pos = magic.size();
  // A decimal number ending in a newline at pos.
  auto number = [&](uint64_t* value) {
    const size_t end = bytes.find('\n', pos);
    if (end == std::string::npos ||
        !absl::SimpleAtoi(absl::string_view(bytes).substr(pos, end - pos), value)) {
      return false;
    }
    pos = end + 1;
    return true;
  };
  uint64_t count = 0;
  if (!number(&count) || count < 1 || count > 16) return bad("bad member count");
  std::vector<std::unique_ptr<regress::Regressor>> models;
  for (uint64_t k = 0; k < count; ++k) {
    uint64_t size = 0;
    if (!number(&size) || size > bytes.size() - pos) return bad(absl::StrCat("member ", k, " is cut short"));
    ASSIGN_OR_RETURN(std::unique_ptr<regress::Regressor> m,
                     regress::Regressor::FromBytes(bytes.substr(pos, size), num_threads));
    models.push_back(std::move(m));
    pos += size;
  }
  if (pos != bytes.size()) return bad("trailing bytes");
  auto model = FromMembers(std::move(models));
  if (!model.ok()) return bad(std::string(model.status().message()));
  return model;
}

absl::StatusOr<std::unique_ptr<LandmarkLabelModel>> LandmarkLabelModel::FromMembers(
    std::vector<std::unique_ptr<regress::Regressor>> members) {
  if (members.empty() || members.size() > 16) {
    return absl::InvalidArgumentError(
        absl::StrCat("a label model has 1 to 16 members, not ", members.size()));
  }
  for (size_t k = 0; k < members.size(); ++k) {
    if (members[k] == nullptr || members[k]->embedding_dim() != 0 ||
        !members[k]->reads_landmarks()) {
      return absl::InvalidArgumentError(
          absl::StrCat("member ", k, " does not read the landmarks alone"));
    }
  }
  return std::unique_ptr<LandmarkLabelModel>(new LandmarkLabelModel(std::move(members)));
}

absl::StatusOr<regress::Embeddings> WithLabelModelWeights(
    const LandmarkLabelModel& model, const regress::Embeddings& rows,
    const std::vector<regress::NormalizedLandmarks>& landmarks) {
  if (landmarks.size() != static_cast<size_t>(rows.rows())) {
    return absl::InvalidArgumentError(absl::StrCat("WithLabelModelWeights: ", landmarks.size(),
                                                   " landmark sets for ", rows.rows(), " rows"));
  }
  ASSIGN_OR_RETURN(Eigen::MatrixXf w, model.Weights(landmarks));
  regress::Embeddings out(rows.rows(), rows.cols() + w.cols());
  out.leftCols(rows.cols()) = rows;
  out.rightCols(w.cols()) = w;
  return out;
}

absl::Status BlendWithLabelModelWeights(const regress::Embeddings& rows, double fraction,
                                        std::vector<regress::Prediction>* predictions) {
  if (!(fraction >= 0 && fraction <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("label model blend ", fraction, " is not in [0, 1]"));
  }
  if (predictions->size() != static_cast<size_t>(rows.rows()) ||
      rows.cols() < motion::kNumWeights) {
    return absl::InvalidArgumentError(
        absl::StrCat("BlendWithLabelModelWeights: ", predictions->size(), " predictions for ",
                     rows.rows(), " rows of ", rows.cols(), " columns"));
  }
  for (size_t i = 0; i < predictions->size(); ++i) {
    if ((*predictions)[i].weights.size() != motion::kNumWeights) {
      return absl::InvalidArgumentError(absl::StrCat(
          "prediction ", i, " has ", (*predictions)[i].weights.size(), " weights, not 52"));
    }
  }
  const float f = static_cast<float>(fraction);
  for (size_t i = 0; i < predictions->size(); ++i) {
    Eigen::VectorXf& w = (*predictions)[i].weights;
    w = (1 - f) * w + f * rows.row(static_cast<Eigen::Index>(i)).tail(motion::kNumWeights).transpose();
  }
  return absl::OkStatus();
}

}  // namespace avatar

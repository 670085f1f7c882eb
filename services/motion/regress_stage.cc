// The "regress" stage of TrackMotion (METHOD.md §9): embeddings e = E(D_S(E(I))) of the
// random segmentation set and of the clip's usable frames (every regress_holdout_every-th
// frame kept out, for the held-out landmark evaluation of the solve stage), then the three
// training stages of the regressor. Output: regress/regressor.pt + report.json.
#include <algorithm>
#include <chrono>
#include <memory>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/deepfake/model.h"
#include "common/fit/expression_fit.h"
#include "common/motion/performance.h"
#include "common/motion/segset_dataset.h"
#include "common/rig/arkit.h"
#include "common/util/status_macros.h"
#include "services/motion/motion_head.h"
#include "services/motion/motion_stages.h"
#include "services/motion/regress_data.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

// Embeds images in chunks so the job shows progress over [from, to].
absl::StatusOr<regress::Embeddings> EmbedWithProgress(const deepfake::DeepfakeModel& model,
                                                      const std::vector<cv::Mat>& crops,
                                                      EmbeddingKind kind, int streams,
                                                      const StageContext& ctx, double from,
                                                      double to, const std::string& what) {
  const int kChunk = 128 * streams;
  const int dim = model.options().latent_dim * (kind == EmbeddingKind::kSwapAndInput ? 2 : 1);
  regress::Embeddings all(static_cast<int>(crops.size()), dim);
  for (size_t i = 0; i < crops.size(); i += kChunk) {
    RETURN_IF_ERROR(ctx.cancel ? ctx.cancel->Check() : absl::OkStatus());
    const size_t end = std::min(crops.size(), i + kChunk);
    std::vector<cv::Mat> chunk(crops.begin() + i, crops.begin() + end);
    ASSIGN_OR_RETURN(regress::Embeddings e,
                     SegmentationEmbeddings(model, chunk, 32, kind, streams));
    all.middleRows(static_cast<int>(i), e.rows()) = e;
    ctx.Report(from + (to - from) * end / crops.size(),
               absl::StrFormat("embedding %s: %d of %d", what, static_cast<int>(end),
                               static_cast<int>(crops.size())));
  }
  return all;
}

// Half real frames, half synthetic samples (each evenly spaced), up to `count` in all: what
// the int8 chain's ranges are calibrated on.
std::vector<cv::Mat> Int8CalibrationSet(const std::vector<cv::Mat>& real,
                                        const std::vector<cv::Mat>& synthetic, int count) {
  std::vector<cv::Mat> out;
  const size_t half = static_cast<size_t>(std::max(1, count / 2));
  for (const std::vector<cv::Mat>* set : {&real, &synthetic}) {
    const size_t n = std::min(half, set->size());
    for (size_t k = 0; k < n; ++k) out.push_back((*set)[k * set->size() / n]);
  }
  return out;
}

// The landmark solver's answers as the regressor's pseudo-labels (RealExample::labelled):
// pose in the aligned crop's camera (CropPose, as the synthetic labels) and the 52 weights.
// Frames are fitted in order, each warm-started from the previous frame when that one was
// labelled (as the landmark solver tracks; a gap or a failed fit restarts cold).
class PseudoLabeller {
 public:
  static absl::StatusOr<std::unique_ptr<PseudoLabeller>> Create(MotionHead head,
                                                                fit::ExpressionFitOptions fit,
                                                                double max_rms_iod) {
    RETURN_IF_ERROR(fit.Validate());
    if (!(max_rms_iod > 0)) {
      return absl::InvalidArgumentError("real_label_max_rms_iod must be > 0");
    }
    auto l = std::unique_ptr<PseudoLabeller>(new PseudoLabeller());
    l->head_ = std::make_unique<MotionHead>(std::move(head));
    ASSIGN_OR_RETURN(fit::ExpressionFitter fitter,
                     fit::ExpressionFitter::Create(l->head_->mesh, l->head_->rig));
    l->fitter_ = std::make_unique<fit::ExpressionFitter>(std::move(fitter));
    l->fit_ = std::move(fit);
    l->max_rms_iod_ = max_rms_iod;
    return l;
  }

  // Labels *ex when the fit succeeds and explains the landmarks; leaves it unlabelled else.
  void Label(const AnalysedFrame& f, regress::RealExample* ex) {
    if (f.frame != last_frame_ + 1 || f.video != last_video_) {
      last_pose_.reset();
      last_weights_.reset();
    }
    last_frame_ = f.frame;
    last_video_ = f.video;
    auto fitted = fitter_->Fit(f.landmarks, f.width, f.height, fit_, last_pose_, last_weights_);
    if (!fitted.ok() || !(fitted->pose.rms_iod <= max_rms_iod_)) {
      last_pose_.reset();
      last_weights_.reset();
      return;
    }
    last_pose_ = fitted->pose.camera.cam_from_world;
    last_weights_ = fitted->weights;
    ex->labelled = true;
    CropPose(fitted->pose.camera.cam_from_world.linear(), f.image_from_crop, &ex->pitch_deg,
             &ex->yaw_deg, &ex->roll_deg);
    ex->weights = fitted->weights.cwiseMax(0.f).cwiseMin(1.f);
  }

 private:
  PseudoLabeller() = default;
  std::unique_ptr<MotionHead> head_;  // the fitter keeps references into it
  std::unique_ptr<fit::ExpressionFitter> fitter_;
  fit::ExpressionFitOptions fit_;
  double max_rms_iod_ = 0;
  int last_frame_ = -2;
  std::string last_video_;
  std::optional<Eigen::Isometry3d> last_pose_;
  std::optional<Eigen::VectorXf> last_weights_;
};

}  // namespace

bool IsRegressHeldOut(int usable_index, int every) {
  return every > 1 && usable_index % every == every / 2;
}

absl::StatusOr<StageResult> RunRegressStage(const MotionStageOptions& options,
                                            const StageContext& ctx) {
  StageResult result;
  if (EffectiveSolver(*ctx.request) != "regressor") {
    result.outputs["skipped"] = "only the regressor solver trains a regressor";
    ctx.Report(1.0, result.outputs["skipped"]);
    return result;
  }
  const auto start = std::chrono::steady_clock::now();
  regress::RegressorOptions ro = options.regressor;
  if (const int steps = ctx.request->motion_options().regressor_steps(); steps > 0) {
    ro.stage1_steps = ro.stage2_steps = ro.stage3_steps = steps;
  }
  RETURN_IF_ERROR(ro.Validate());
  ASSIGN_OR_RETURN(std::string model_key, ctx.Input("train.model"));
  ASSIGN_OR_RETURN(std::string segset_prefix, ctx.Input("synth-dataset.dataset"));
  ASSIGN_OR_RETURN(std::string frames_key, ctx.Input("analyze.frames"));
  const int streams = ChainStreams(options.chain_streams);
  ASSIGN_OR_RETURN(auto model, deepfake::DeepfakeModel::Load(*ctx.store, model_key,
                                                             ChainModelThreads(streams)));
  const int res = model->options().resolution;

  // Synthetic: the (refined, when the refine stage ran) segmentation set, aligned like the
  // real crops and labelled.
  auto refined = ctx.Input("refine.dataset");
  if (refined.ok()) segset_prefix = *refined;
  ASSIGN_OR_RETURN(motion::SegSetDataset ds, motion::ReadSegSetManifest(ctx.store, segset_prefix));
  // The real frames' landmark labels are the detector's; with an avatar, the synthetic labels
  // are the rig's markers moved to where the detector puts them on this avatar (its marker
  // calibration), so the two label sets mean the same points.
  // The refine stage's table when it made one (its gap solves ran the same calibration).
  nlohmann::json calibration_report;
  ASSIGN_OR_RETURN(std::optional<fit::MarkerCalibration> calibration,
                   GetMarkerCalibration(ctx, "refine.marker_calibration"));
  // The head, loaded once for whichever of the calibration and the pseudo-labels needs it.
  std::optional<MotionHead> head;
  if (!calibration.has_value() || ro.real_label_weight > 0) {
    ASSIGN_OR_RETURN(head, LoadMotionHead(ctx));
  }
  if (calibration.has_value()) {
    calibration_report = {{"applied", true}, {"from", "refine"}};
  } else {
    if (!head->texture_image.empty()) {
      ctx.Report(0.0, "calibrating the landmarks on renders of the avatar");
    }
    ASSIGN_OR_RETURN(calibration, MarkerCalibrationFor(options, ctx, *head, &calibration_report));
  }
  ASSIGN_OR_RETURN(std::vector<AlignedSynthetic> aligned,
                   AlignSegSet(ctx.store, ds, res, ctx.cancel, &*calibration));
  if (!calibration->IsZero()) {
    ro.real_landmark_weight = options.calibrated_real_landmark_weight;
    RETURN_IF_ERROR(ro.Validate());
  }
  // The landmark inputs need the synthetic rows' landmarks in the detector's definition, with
  // its error measured: an avatar's marker calibration. Without one (the template head) the
  // regressor reads the embedding alone, as everything before session 21 was measured.
  std::string landmark_inputs_off;
  if (ro.landmark_inputs && !calibration->HasNoiseModel()) {
    ro.landmark_inputs = false;
    landmark_inputs_off = "no marker calibration with the detector's error (the template head)";
  }
  if (ro.landmark_inputs && options.regressor_landmark_input_noise > 0) {
    for (double v : calibration->noise_iod) {
      ro.landmark_input_noise_iod.push_back(
          std::min(1.0, options.regressor_landmark_input_noise * v));
    }
    RETURN_IF_ERROR(ro.Validate());
  }
  std::vector<cv::Mat> synth_crops;
  std::vector<regress::SyntheticExample> synth;
  for (AlignedSynthetic& a : aligned) {
    synth_crops.push_back(a.crop);
    synth.push_back(std::move(a.label));
  }
  ctx.Report(0.05, absl::StrCat(synth.size(), " synthetic samples aligned"));

  // Real: the usable frames' aligned crops with the detector's landmarks, and, when stage 3
  // weighs them (real_label_weight > 0), the landmark solver's pose and weights as
  // pseudo-labels where its fit explains the landmarks (fit RMS <= real_label_max_rms_iod).
  ASSIGN_OR_RETURN(AnalysedFrameSet frames, ReadAnalysedFrames(ctx.store, frames_key));
  // The pseudo-labels' weights from a model of the detector learned on renders of the head.
  std::unique_ptr<LandmarkLabelModel> label_model;
  nlohmann::json label_model_report;
  std::string pseudo_labels = "landmark fit";
  LandmarkLabelModelOptions lmo = options.label_model;
  const int label_renders = ctx.request->motion_options().label_model_renders();
  if (label_renders > 0) lmo.renders = label_renders;
  if (const int steps = ctx.request->motion_options().regressor_steps(); steps > 0) {
    lmo.steps = steps;
  }
  if (ro.real_label_weight > 0 && !frames.frames.empty() &&
      options.regressor_pseudo_labels == MotionStageOptions::PseudoLabels::kLandmarkModel) {
    if (label_renders == -1) {
      label_model_report = {{"off", "MotionOptions.label_model_renders = -1"}};
    } else if (head->texture_image.empty() || !calibration->HasNoiseModel()) {
      label_model_report = {{"off", "no texture to render or no detector error measured (the "
                                    "template head)"}};
    } else {
      ASSIGN_OR_RETURN(render::Texture texture, DecodeTexture(head->texture_image));
      LabelModelView view;
      view.width = frames.frames[0].width;
      view.height = frames.frames[0].height;
      view.fov_x_deg = options.landmark_fit.rigid.fov_x_deg;
      std::vector<double> iods;
      for (const AnalysedFrame& f : frames.frames) {
        iods.push_back((f.landmarks[36] - f.landmarks[45]).norm());
      }
      std::nth_element(iods.begin(), iods.begin() + iods.size() / 2, iods.end());
      view.face_iod_px = iods[iods.size() / 2];
      ctx.Report(0.0, "training the pseudo-labels' landmark model on renders of the avatar");
      LandmarkLabelModelReport lr;
      ASSIGN_OR_RETURN(
          label_model,
          LandmarkLabelModel::Train(
              head->mesh, head->rig, texture, view,
              std::vector<double>(calibration->noise_iod.begin(), calibration->noise_iod.end()),
              lmo, ctx.cancel,
              [&](const std::string& message) { ctx.Report(0.0, message); },
              &lr));
      pseudo_labels = "landmark model";
      label_model_report = {{"renders", lr.renders},
                            {"detected", lr.detected},
                            {"distance_m", lr.distance_m},
                            {"input_noise", lmo.input_noise},
                            {"render_seconds", lr.render_seconds},
                            {"training_seconds", lr.training_seconds}};
    }
  }
  std::unique_ptr<PseudoLabeller> labeller;
  if (ro.real_label_weight > 0) {
    fit::ExpressionFitOptions fo = options.landmark_fit;
    fo.calibration = *calibration;
    ASSIGN_OR_RETURN(labeller, PseudoLabeller::Create(*std::move(head), fo,
                                                      options.real_label_max_rms_iod));
  }
  std::vector<cv::Mat> real_crops;
  std::vector<regress::RealExample> real;
  int held_out = 0, labelled = 0;
  std::vector<int> label_frames;
  std::vector<float> label_jaw_open;
  // RealExample::frame: the frame numbers, each further video's shifted past the last one's
  // by more than any interpolation gap, so frames of two videos are never neighbours.
  int time_offset = 0, last_time = -1;
  for (size_t i = 0; i < frames.frames.size(); ++i) {
    RETURN_IF_ERROR(ctx.cancel ? ctx.cancel->Check() : absl::OkStatus());
    const AnalysedFrame& f = frames.frames[i];
    regress::RealExample ex;
    if (i > 0 && f.video != frames.frames[i - 1].video) {
      time_offset = last_time + 1 + ro.real_interpolation_max_gap - f.frame;
    }
    ex.frame = f.frame + time_offset;
    last_time = ex.frame;
    // Every frame is solved (the fits warm-start from the previous frame), held out or not.
    if (labeller != nullptr) labeller->Label(f, &ex);
    if (IsRegressHeldOut(static_cast<int>(i), options.regress_holdout_every)) {
      ++held_out;
      continue;
    }
    ASSIGN_OR_RETURN(cv::Mat img, GetImage(ctx.store, f.crop_key));
    ex.landmarks = CropLandmarks(f.landmarks, f.image_from_crop, img.cols);
    if (ex.labelled && label_model != nullptr) {
      ASSIGN_OR_RETURN(ex.weights, label_model->Weights(ex.landmarks));
    }
    if (ex.labelled) {  // for scoring the labels against a synthetic clip's truth
      label_frames.push_back(f.frame);
      label_jaw_open.push_back(ex.weights(rig::kJawOpen));
    }
    labelled += ex.labelled ? 1 : 0;
    real.push_back(std::move(ex));
    real_crops.push_back(img);
  }
  if (labeller != nullptr) {
    ctx.Report(0.05, absl::StrCat(labelled, " of ", real.size(),
                                  " training frames pseudo-labelled by the landmark solver"));
  }
  const EmbeddingKind kind = options.regressor_reads_input_latent ? EmbeddingKind::kSwapAndInput
                                                                   : EmbeddingKind::kSwap;
  // The int8 chain: calibrated here on the frames and the synthetic samples it embeds, and
  // the calibration stored, so the solve stage runs the very embeddings trained on.
  std::string int8_calibration;
  if (RegressorInt8(options, *ctx.request)) {
    ctx.Report(0.05, "calibrating the int8 chain");
    ASSIGN_OR_RETURN(model, model->Int8(Int8CalibrationSet(real_crops, synth_crops,
                                                           options.int8.max_calibration_images),
                                        options.int8));
    ASSIGN_OR_RETURN(int8_calibration, model->Int8Calibration());
  }
  ASSIGN_OR_RETURN(regress::Embeddings synth_e,
                   EmbedWithProgress(*model, synth_crops, kind, streams, ctx, 0.05, 0.20,
                                     "synthetic samples"));
  ASSIGN_OR_RETURN(regress::Embeddings real_e,
                   EmbedWithProgress(*model, real_crops, kind, streams, ctx, 0.20, 0.30,
                                     "video frames"));

  // The synthetic samples' landmark labels: the label model's input, and the scoring's below.
  std::vector<regress::NormalizedLandmarks> synth_landmarks;
  for (const regress::SyntheticExample& s : synth) synth_landmarks.push_back(s.landmarks);
  // The label model's weights as inputs beside the embedding.
  const bool reads_label_model = options.regressor_reads_label_model && label_model != nullptr;
  if (reads_label_model) {
    std::vector<regress::NormalizedLandmarks> real_m;
    for (const regress::RealExample& r : real) real_m.push_back(r.landmarks);
    ASSIGN_OR_RETURN(synth_e, WithLabelModelWeights(*label_model, synth_e, synth_landmarks));
    ASSIGN_OR_RETURN(real_e, WithLabelModelWeights(*label_model, real_e, real_m));
    ro.shared_statistics_columns = motion::kNumWeights;
    if (options.label_model_reads_noised_landmarks && ro.landmark_inputs) {
      const LandmarkLabelModel* m = label_model.get();
      ro.shared_columns_of_landmarks = [m](const std::vector<regress::NormalizedLandmarks>& l) {
        return m->Weights(l);
      };
    }
  }

  auto progress = [&](double f, const std::string& m) { ctx.Report(0.30 + 0.68 * f, m); };
  ASSIGN_OR_RETURN(auto regressor,
                   regress::Regressor::Train(synth_e, synth, real_e, real, ro, ctx.cancel, progress));
  ASSIGN_OR_RETURN(std::string bytes, regressor->ToBytes());
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string key = ctx.output_prefix() + "regressor.pt";
  RETURN_IF_ERROR(ctx.store->Put(key, bytes).status());
  RETURN_IF_ERROR(PutMarkerCalibration(ctx, *calibration, &result));
  if (reads_label_model) {
    ASSIGN_OR_RETURN(std::string label_bytes, label_model->ToBytes());
    const std::string label_key = ctx.output_prefix() + "label_model.bin";
    RETURN_IF_ERROR(ctx.store->Put(label_key, label_bytes).status());
    result.outputs["label_model"] = label_key;
  }
  if (!int8_calibration.empty()) {
    const std::string int8_key = ctx.output_prefix() + "int8_calibration.json";
    RETURN_IF_ERROR(ctx.store->Put(int8_key, int8_calibration).status());
    result.outputs["int8_calibration"] = int8_key;
  }
  // Its fit on the synthetic training samples: what it reads where the swap is perfect.
  ctx.Report(0.99, "scoring the synthetic fit");
  ASSIGN_OR_RETURN(std::vector<regress::Prediction> synth_pred,
                   regressor->Predict(synth_e, synth_landmarks,
                                      regress::Regressor::Domain::kSynthetic));
  ASSIGN_OR_RETURN(regress::LabelErrors fit, regress::CompareToLabels(synth_pred, synth));
  const regress::TrainingReport& r = regressor->report();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::string report_key = ctx.output_prefix() + "report.json";
  RETURN_IF_ERROR(PutJson(
      ctx.store, report_key,
      {{"synthetic_samples", synth.size()},
       {"real_frames_trained", real.size()},
       {"real_frames_pseudo_labelled", labelled},
       {"real_label_weight", ro.real_label_weight},
       {"pseudo_labels", ro.real_label_weight > 0 ? pseudo_labels : "none"},
       {"label_model", label_model_report},
       {"pseudo_label_jaw_open", {{"frames", label_frames}, {"values", label_jaw_open}}},
       {"embedding", options.regressor_reads_input_latent ? "[E(D_S(E(I))), E(I)]" : "E(D_S(E(I)))"},
       {"landmark_inputs", ro.landmark_inputs},
       {"landmark_inputs_off", landmark_inputs_off},
       {"landmark_input_noise", ro.landmark_input_noise_iod.empty()
                                    ? 0.0
                                    : options.regressor_landmark_input_noise},
       {"real_landmark_input_noise_scale",
        ro.landmark_input_noise_iod.empty() ? 0.0 : ro.real_landmark_input_noise_scale},
       {"reads_label_model", reads_label_model},
       {"label_model_reads_noised_landmarks", static_cast<bool>(ro.shared_columns_of_landmarks)},
       {"real_embedding_noise", ro.real_embedding_noise},
       {"real_interpolation_fraction", ro.real_interpolation_fraction},
       {"chain_precision", model->is_int8() ? "int8" : "float"},
       {"real_standardization", r.real_standardized_separately ? "real frames' own" : "synthetic"},
       {"real_frames_held_out", held_out},
       {"chain_streams", streams},
       {"holdout_every", options.regress_holdout_every},
       {"steps", {ro.stage1_steps, ro.stage2_steps, ro.stage3_steps}},
       {"stage1", {{"pose", r.stage1_pose}, {"jaw", r.stage1_jaw}, {"expression", r.stage1_expression}}},
       {"stage2", {{"landmark_hinge", r.stage2_landmark_hinge}}},
       {"stage3",
        {{"pose", r.stage3_pose},
         {"jaw", r.stage3_jaw},
         {"expression", r.stage3_expression},
         {"synthetic_hinge", r.stage3_synthetic_hinge},
         {"real_hinge", r.stage3_real_hinge},
         {"real_label", r.stage3_real_label}}},
       {"synthetic_fit",
        {{"what", "the regressor on its own synthetic training samples (label terms of the "
                  "motion evaluation)"},
         {"pose_mae_deg", fit.pose_mae_deg},
         {"jaw_open_mae", fit.jaw_open_mae},
         {"weights_rmse", fit.weights_rmse}}},
       {"marker_calibration", calibration_report},
       {"real_landmark_weight", ro.real_landmark_weight},
       {"training_seconds", r.seconds},
       {"stage_seconds", seconds}}));
  result.outputs["model"] = key;
  result.AddArtifact("regress/report.json", report_key, "application/json");
  ctx.Report(1.0, absl::StrFormat("regressor trained in %.0f s", seconds));
  return result;
}

}  // namespace avatar

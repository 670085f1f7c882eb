// The "regress" stage of TrackMotion (METHOD.md §9): embeddings e = E(D_S(E(I))) of the
// random segmentation set and of the clip's usable frames (every regress_holdout_every-th
// frame kept out, for the held-out landmark evaluation of the solve stage), then the three
// training stages of the regressor. Output: regress/regressor.pt + report.json.
#include <chrono>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/deepfake/model.h"
#include "common/motion/segset_dataset.h"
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
                                                      const StageContext& ctx, double from,
                                                      double to, const std::string& what) {
  constexpr int kChunk = 128;
  regress::Embeddings all(static_cast<int>(crops.size()), model.options().latent_dim);
  for (size_t i = 0; i < crops.size(); i += kChunk) {
    RETURN_IF_ERROR(ctx.cancel ? ctx.cancel->Check() : absl::OkStatus());
    const size_t end = std::min(crops.size(), i + kChunk);
    std::vector<cv::Mat> chunk(crops.begin() + i, crops.begin() + end);
    ASSIGN_OR_RETURN(regress::Embeddings e, SegmentationEmbeddings(model, chunk));
    all.middleRows(static_cast<int>(i), e.rows()) = e;
    ctx.Report(from + (to - from) * end / crops.size(),
               absl::StrFormat("embedding %s: %d of %d", what, static_cast<int>(end),
                               static_cast<int>(crops.size())));
  }
  return all;
}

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
  ASSIGN_OR_RETURN(auto model, deepfake::DeepfakeModel::Load(*ctx.store, model_key));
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
  if (calibration.has_value()) {
    calibration_report = {{"applied", true}, {"from", "refine"}};
  } else {
    ASSIGN_OR_RETURN(MotionHead head, LoadMotionHead(ctx));
    if (!head.texture_image.empty()) {
      ctx.Report(0.0, "calibrating the landmarks on renders of the avatar");
    }
    ASSIGN_OR_RETURN(calibration, MarkerCalibrationFor(options, ctx, head, &calibration_report));
  }
  ASSIGN_OR_RETURN(std::vector<AlignedSynthetic> aligned,
                   AlignSegSet(ctx.store, ds, res, ctx.cancel, &*calibration));
  if (!calibration->IsZero()) {
    ro.real_landmark_weight = options.calibrated_real_landmark_weight;
    RETURN_IF_ERROR(ro.Validate());
  }
  std::vector<cv::Mat> synth_crops;
  std::vector<regress::SyntheticExample> synth;
  for (AlignedSynthetic& a : aligned) {
    synth_crops.push_back(a.crop);
    synth.push_back(std::move(a.label));
  }
  ctx.Report(0.05, absl::StrCat(synth.size(), " synthetic samples aligned"));

  // Real: the usable frames' aligned crops with the detector's landmarks (no pose labels).
  ASSIGN_OR_RETURN(AnalysedFrameSet frames, ReadAnalysedFrames(ctx.store, frames_key));
  std::vector<cv::Mat> real_crops;
  std::vector<regress::RealExample> real;
  int held_out = 0;
  for (size_t i = 0; i < frames.frames.size(); ++i) {
    if (IsRegressHeldOut(static_cast<int>(i), options.regress_holdout_every)) {
      ++held_out;
      continue;
    }
    const AnalysedFrame& f = frames.frames[i];
    ASSIGN_OR_RETURN(cv::Mat img, GetImage(ctx.store, f.crop_key));
    regress::RealExample ex;
    ex.landmarks = CropLandmarks(f.landmarks, f.image_from_crop, img.cols);
    real.push_back(ex);
    real_crops.push_back(img);
  }
  ASSIGN_OR_RETURN(regress::Embeddings synth_e,
                   EmbedWithProgress(*model, synth_crops, ctx, 0.05, 0.20, "synthetic samples"));
  ASSIGN_OR_RETURN(regress::Embeddings real_e,
                   EmbedWithProgress(*model, real_crops, ctx, 0.20, 0.30, "video frames"));

  auto progress = [&](double f, const std::string& m) { ctx.Report(0.30 + 0.68 * f, m); };
  ASSIGN_OR_RETURN(auto regressor,
                   regress::Regressor::Train(synth_e, synth, real_e, real, ro, ctx.cancel, progress));
  ASSIGN_OR_RETURN(std::string bytes, regressor->ToBytes());
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string key = ctx.output_prefix() + "regressor.pt";
  RETURN_IF_ERROR(ctx.store->Put(key, bytes).status());
  RETURN_IF_ERROR(PutMarkerCalibration(ctx, *calibration, &result));
  // Its fit on the synthetic training samples: what it reads where the swap is perfect.
  ctx.Report(0.99, "scoring the synthetic fit");
  ASSIGN_OR_RETURN(std::vector<regress::Prediction> synth_pred, regressor->Predict(synth_e));
  ASSIGN_OR_RETURN(regress::LabelErrors fit, regress::CompareToLabels(synth_pred, synth));
  const regress::TrainingReport& r = regressor->report();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::string report_key = ctx.output_prefix() + "report.json";
  RETURN_IF_ERROR(PutJson(
      ctx.store, report_key,
      {{"synthetic_samples", synth.size()},
       {"real_frames_trained", real.size()},
       {"real_frames_held_out", held_out},
       {"holdout_every", options.regress_holdout_every},
       {"steps", {ro.stage1_steps, ro.stage2_steps, ro.stage3_steps}},
       {"stage1", {{"pose", r.stage1_pose}, {"jaw", r.stage1_jaw}, {"expression", r.stage1_expression}}},
       {"stage2", {{"landmark_hinge", r.stage2_landmark_hinge}}},
       {"stage3",
        {{"pose", r.stage3_pose},
         {"jaw", r.stage3_jaw},
         {"expression", r.stage3_expression},
         {"synthetic_hinge", r.stage3_synthetic_hinge},
         {"real_hinge", r.stage3_real_hinge}}},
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

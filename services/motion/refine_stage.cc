// The "refine" stage of TrackMotion (METHOD.md §7.1–7.2), for the regressor: in the trained
// segmentation deepfake's latent space, drop the synthetic samples farthest from the real
// frames (contraction), solve the real frames farthest from the synthetic set with the
// landmark fitter (the gaps), render each gap solve plus jittered copies and interpolations
// with T_seg (expansion), and keep the new samples no farther from the real set than the
// contraction's cut (pruning again). Output: a new segmentation set under refine/dataset.
// Adaptation: the deepfake is not retrained on the refined set (CPU budget); the refined set
// trains the regressor.
#include <algorithm>

#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/deepfake/latent_analysis.h"
#include "common/deepfake/model.h"
#include "common/face/head_face_template.h"
#include "common/fit/expression_fit.h"
#include "common/motion/dataset_expansion.h"
#include "common/motion/segset_dataset.h"
#include "common/texture/texture_image.h"
#include "common/util/status_macros.h"
#include "services/motion/motion_head.h"
#include "services/motion/motion_stages.h"
#include "services/motion/regress_data.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

absl::Status CheckCancel(const StageContext& ctx) {
  return ctx.cancel ? ctx.cancel->Check() : absl::OkStatus();
}

// The smallest outlier score among the dropped samples: anything scoring below it would
// have survived the contraction. Without a contraction, the largest kept score.
double ContractionCut(const std::vector<double>& scores, const std::vector<int>& dropped) {
  if (dropped.empty()) return *std::max_element(scores.begin(), scores.end());
  double cut = scores[dropped[0]];
  for (int i : dropped) cut = std::min(cut, scores[i]);
  return cut;
}

}  // namespace

absl::StatusOr<StageResult> RunRefineStage(const MotionStageOptions& options,
                                           const StageContext& ctx) {
  StageResult result;
  const motion::DatasetExpansionOptions& eo = options.expansion;
  RETURN_IF_ERROR(eo.Validate());
  if (EffectiveSolver(*ctx.request) != "regressor") {
    result.outputs["skipped"] = "only the regressor solver trains on the refined set";
    ctx.Report(1.0, result.outputs["skipped"]);
    return result;
  }
  if (eo.contraction_percent == 0 && eo.expansion_percent == 0) {
    result.outputs["skipped"] = "contraction and expansion are both off";
    ctx.Report(1.0, result.outputs["skipped"]);
    return result;
  }
  ASSIGN_OR_RETURN(std::string model_key, ctx.Input("train.model"));
  ASSIGN_OR_RETURN(std::string segset_prefix, ctx.Input("synth-dataset.dataset"));
  ASSIGN_OR_RETURN(std::string frames_key, ctx.Input("analyze.frames"));
  ASSIGN_OR_RETURN(auto model, deepfake::DeepfakeModel::Load(*ctx.store, model_key));
  const int res = model->options().resolution;
  ASSIGN_OR_RETURN(motion::SegSetDataset ds, motion::ReadSegSetManifest(ctx.store, segset_prefix));
  ASSIGN_OR_RETURN(AnalysedFrameSet frames, ReadAnalysedFrames(ctx.store, frames_key));
  // Only the frames the regressor trains on: its held-out frames stay unseen here too (a
  // gap solve of one would leak it into the training set).
  std::vector<AnalysedFrame> training;
  for (size_t i = 0; i < frames.frames.size(); ++i) {
    if (!IsRegressHeldOut(static_cast<int>(i), options.regress_holdout_every)) {
      training.push_back(std::move(frames.frames[i]));
    }
  }
  frames.frames = std::move(training);
  const int n_synth = static_cast<int>(ds.samples.size());
  const int n_real = static_cast<int>(frames.frames.size());
  const int k = std::min(eo.knn, std::min(n_synth, n_real) - 1);
  if (k < 1) {
    result.outputs["skipped"] = absl::StrCat("too few samples for latent neighbours (", n_synth,
                                             " synthetic, ", n_real, " real)");
    ctx.Report(1.0, result.outputs["skipped"]);
    return result;
  }

  // Latents E(I) of both sets, aligned the same way the deepfake was trained.
  ASSIGN_OR_RETURN(std::vector<AlignedSynthetic> aligned, AlignSegSet(ctx.store, ds, res, ctx.cancel));
  std::vector<cv::Mat> synth_crops;
  for (const AlignedSynthetic& a : aligned) synth_crops.push_back(a.crop);
  ASSIGN_OR_RETURN(std::vector<cv::Mat> real_crops, ReadFrameCrops(ctx.store, frames, ctx.cancel));
  ctx.Report(0.1, "encoding both sets");
  ASSIGN_OR_RETURN(deepfake::Latents synth_latents, model->Encode(synth_crops));
  ASSIGN_OR_RETURN(deepfake::Latents real_latents, model->Encode(real_crops));
  ASSIGN_OR_RETURN(deepfake::CrossSetDistances synth_to_real,
                   deepfake::DistancesToSet(synth_latents, real_latents, k));
  ASSIGN_OR_RETURN(deepfake::CrossSetDistances real_to_synth,
                   deepfake::DistancesToSet(real_latents, synth_latents, k));
  ASSIGN_OR_RETURN(std::vector<int> dropped,
                   deepfake::SelectFarthest(synth_to_real.outlier_score, eo.contraction_percent));
  ASSIGN_OR_RETURN(std::vector<int> gaps,
                   deepfake::SelectFarthest(real_to_synth.outlier_score, eo.expansion_percent));
  const double cut = ContractionCut(synth_to_real.outlier_score, dropped);
  ctx.Report(0.3, absl::StrFormat("%d synthetic outliers, %d real gaps", static_cast<int>(dropped.size()),
                                  static_cast<int>(gaps.size())));

  // Gap solves by the landmark fitter, then their expansion.
  ASSIGN_OR_RETURN(MotionHead head, LoadMotionHead(ctx));
  ASSIGN_OR_RETURN(fit::ExpressionFitter fitter, fit::ExpressionFitter::Create(head.mesh, head.rig));
  nlohmann::json calibration_report;
  ASSIGN_OR_RETURN(const fit::ExpressionFitOptions fit_options,
                   LandmarkFitOptionsFor(options, ctx, head, &calibration_report));
  std::vector<motion::RigSample> gap_solves;
  for (int g : gaps) {
    RETURN_IF_ERROR(CheckCancel(ctx));
    const AnalysedFrame& f = frames.frames[g];
    auto fitted = fitter.Fit(f.landmarks, f.width, f.height, fit_options);
    if (!fitted.ok()) continue;  // a frame the fitter cannot explain adds nothing
    motion::FrameSolve pose;
    PoseFromCamera(fitted->pose.camera.cam_from_world, &pose);
    motion::RigSample s;
    s.pitch_deg = pose.pitch_deg;
    s.yaw_deg = pose.yaw_deg;
    s.roll_deg = pose.roll_deg;
    s.weights = fitted->weights;
    gap_solves.push_back(std::move(s));
  }
  ASSIGN_OR_RETURN(std::vector<motion::RigSample> candidates,
                   motion::ExpandGaps(gap_solves, eo, n_synth));

  // Render the candidates with T_seg and score them against the real set.
  const motion::RandomRigSetOptions& so = options.synthetic;
  ASSIGN_OR_RETURN(auto renderer, motion::PosedHeadRenderer::Create(head.mesh, head.rig, so.resolution,
                                                                    so.fov_x_deg, so.fill));
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  std::vector<motion::SegSample> rendered;
  std::vector<cv::Mat> cand_crops;
  for (size_t i = 0; i < candidates.size(); ++i) {
    RETURN_IF_ERROR(CheckCancel(ctx));
    motion::SegSample sample;
    RETURN_IF_ERROR(renderer->Render(candidates[i], so.render, &sample));
    ASSIGN_OR_RETURN(AlignedSynthetic a,
                     AlignSynthetic(texture::Bgr8FromRgb(sample.segmentation), sample.landmarks,
                                    sample.camera.cam_from_world.linear(), sample.params.weights,
                                    tmpl, res));
    cand_crops.push_back(a.crop);
    rendered.push_back(std::move(sample));
    ctx.Report(0.3 + 0.4 * (i + 1) / candidates.size(), "rendering the expansion");
  }
  std::vector<bool> keep_candidate(rendered.size(), true);
  int pruned = 0;
  if (!cand_crops.empty()) {
    ASSIGN_OR_RETURN(deepfake::Latents cand_latents, model->Encode(cand_crops));
    ASSIGN_OR_RETURN(deepfake::CrossSetDistances cand_to_real,
                     deepfake::DistancesToSet(cand_latents, real_latents, k));
    for (size_t i = 0; i < rendered.size(); ++i) {
      keep_candidate[i] = cand_to_real.outlier_score[i] <= cut;
      pruned += keep_candidate[i] ? 0 : 1;
    }
  }

  // The refined set: the kept originals, then the kept new samples.
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string prefix = ctx.output_prefix() + "dataset";
  motion::SegSetWriter writer(ctx.store, prefix, so);
  std::vector<bool> drop(n_synth, false);
  for (int i : dropped) drop[i] = true;
  for (int i = 0; i < n_synth; ++i) {
    RETURN_IF_ERROR(CheckCancel(ctx));
    if (drop[i]) continue;
    ASSIGN_OR_RETURN(motion::SegSample s, motion::ReadSegSetSample(ctx.store, ds.samples[i]));
    RETURN_IF_ERROR(writer.Add(s));
    if (i % 50 == 0) ctx.Report(0.7 + 0.25 * (i + 1) / n_synth, "writing the refined set");
  }
  int added = 0;
  for (size_t i = 0; i < rendered.size(); ++i) {
    if (!keep_candidate[i]) continue;
    RETURN_IF_ERROR(writer.Add(rendered[i]));
    ++added;
  }
  ASSIGN_OR_RETURN(ObjectInfo manifest, writer.Finish());
  const std::string report_key = ctx.output_prefix() + "report.json";
  RETURN_IF_ERROR(PutJson(ctx.store, report_key,
                          {{"synthetic_in", n_synth},
                           {"real_frames", n_real},  // the regressor's training frames
                           {"knn", k},
                           {"contraction_percent", eo.contraction_percent},
                           {"dropped_synthetic", dropped.size()},
                           {"outlier_cut", cut},
                           {"expansion_percent", eo.expansion_percent},
                           {"real_gaps", gaps.size()},
                           {"gaps_solved", gap_solves.size()},
                           {"candidates", candidates.size()},
                           {"candidates_pruned", pruned},
                           {"added", added},
                           {"synthetic_out", n_synth - static_cast<int>(dropped.size()) + added},
                           {"marker_calibration", calibration_report}}));
  RETURN_IF_ERROR(PutMarkerCalibration(ctx, fit_options.calibration, &result));
  result.outputs["dataset"] = prefix;
  result.AddArtifact("refine/manifest.json", manifest.key, "application/json");
  result.AddArtifact("refine/report.json", report_key, "application/json");
  ctx.Report(1.0, absl::StrFormat("refined set: %d dropped, %d added",
                                  static_cast<int>(dropped.size()), added));
  return result;
}

}  // namespace avatar

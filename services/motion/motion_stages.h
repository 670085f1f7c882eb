// Stages of the motion worker (issue #7, METHOD.md §7–9): "synth-dataset" (the random
// segmentation set), "refine" (its contraction and expansion, §7.1–7.2, refine_stage.cc),
// "regress" (the learned regressor of §9, regress_stage.cc), "solve"
// (per-frame head pose + 52 ARKit weights) and "export" (animated performance.glb, Live Link
// Face CSV, JSON curves, preview MP4). Solvers: "regressor" (default: MLPs on
// e = E(D_S(E(crop)))), "inverse-rendering" (METHOD.md §8: the segmentation deepfake
// D_S(E(I)) of each frame's aligned crop, matched by the differentiable T_seg render from
// the landmark solve, with a landmark term that keeps it near the detected landmarks) and "landmarks" (pose + weights fitted to the 68 landmarks;
// synth-dataset, train and regress are skipped).
#ifndef AVATAR_SERVICES_MOTION_MOTION_STAGES_H_
#define AVATAR_SERVICES_MOTION_MOTION_STAGES_H_

#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "common/deepfake/options.h"
#include "common/diffrender/inverse_render.h"
#include "common/fit/expression_fit.h"
#include "common/motion/dataset_expansion.h"
#include "common/motion/preview_video.h"
#include "common/motion/random_rig_set.h"
#include "common/regress/regressor.h"
#include "services/motion/head_calibration.h"
#include "services/motion/landmark_label_model.h"
#include "services/motion/motion_head.h"
#include "services/stage/stage.h"

namespace avatar {

struct MotionStageOptions {
  // The random segmentation set (count sized for 2 cores; MotionOptions.synthetic_samples
  // overrides it).
  motion::RandomRigSetOptions synthetic = [] {
    motion::RandomRigSetOptions o;
    o.count = 1000;
    return o;
  }();
  diffrender::InverseRenderOptions inverse_rendering;
  // Weight of inverse rendering's landmark term (diffrender::LandmarkAnchor: the landmark
  // solve's calibrated markers against the detected landmarks, normalised by the
  // inter-ocular distance) against its image term; 0: the image term alone (METHOD.md §8 as
  // written). Where the segmentation deepfake's swap is wrong, the image term alone walks
  // away from a good landmark solve: on two synthetic avatar clips pose MAE 9.9° / 4.4° with
  // the image alone, 0.90° / 1.37° at 1000 (chosen on the second clip among 10, 100, 1000;
  // docs/PERFORMANCE.md "Inverse rendering with a landmark term"). Each landmark is weighted
  // by the detector's noise as landmark_fit weights it (weight_by_detector_noise).
  // Since session 12: 0.42° / 0.59°, jawOpen 0.060 / 0.045.
  double inverse_rendering_landmark_weight = 1000;
  // The landmark term carries landmark_fit's priors on the weights (LandmarkAnchor::prior =
  // landmark_fit.PriorPerShape(), l1_prior), so that term alone has the landmark solve's
  // minimum and only the image term moves a solve away from it. Without them (before
  // session 14) the solve moved toward the landmarks' unregularised fit, weights chasing the
  // detector's noise: on the still face 0.073 weight change per frame against the landmark
  // solve's 0.028. With them, 0.029; on the two synthetic avatar clips pose 0.42° / 0.59° ->
  // 0.39° / 0.53°, jawOpen 0.060 / 0.045 -> 0.046 / 0.051 (docs/PERFORMANCE.md, session 14).
  // false: no prior.
  bool inverse_rendering_landmark_prior = true;
  fit::ExpressionFitOptions landmark_fit;
  // Calibrates landmark_fit's markers to dlib on renders of the avatar (its mesh and texture)
  // before the landmark solves (solve, refine's gap solves); the template head has no
  // texture and is fitted uncalibrated. renders = 0 turns it off.
  HeadCalibrationOptions marker_calibration;
  motion::PreviewOptions preview;
  // Preview frames rendered per second of video at most (all frames below this rate).
  double preview_max_fps = 30;
  // Contraction and expansion of the synthetic set for the regressor (METHOD.md §7.1–7.2).
  motion::DatasetExpansionOptions expansion;
  // The learned regressor (MotionOptions.regressor_steps overrides its step counts). One
  // torch thread: its MLPs are too small to gain from two, and lose much when the cores are
  // shared (common/regress/README.md).
  // The stage-3 real-frame hinge weighs 50x with delta 0.003: on motion_eval's synthetic
  // clip (docs/PERFORMANCE.md) the library defaults (1x, 0.01) left a 16° yaw bias on real
  // crops; these gave the lowest held-out landmark error of the settings tried.
  // Stage 3 also fits the landmark solver's pose and weights on the training frames
  // (pseudo-labels, real_label_max_rms_iod below) at 50x: the segmentation swap of a real
  // frame is not the synthetic render its embedding is read as, and the hinge alone left
  // a 3.5° pose error on an avatar's synthetic clip; 50x gave the lowest held-out landmark
  // error of 0, 1, 5, 20, 50 and 200x (docs/PERFORMANCE.md, "pseudo-labels").
  // The real frames' embeddings are standardised by their own mean (and deviation, where it
  // is larger than the synthetic set's): with the input latent below, the real E(I) of one
  // clip's deepfake sat where no synthetic render goes, and stage 3 could not fit its labels
  // (docs/PERFORMANCE.md, session 13).
  regress::RegressorOptions regressor = [] {
    regress::RegressorOptions o;
    o.num_threads = 1;
    o.real_landmark_weight = 50;
    o.landmark_delta = 0.003;
    o.real_label_weight = 50;
    o.standardize_real_separately = true;
    // J's and W's outputs reach 0 at a finite logit: on two avatar clips, re-run with seeds
    // 1 and 2, jawOpen MAE 0.066 -> 0.058 and 0.079 -> 0.068, the 52-weight RMSE lower in all
    // four runs (docs/PERFORMANCE.md, session 20).
    o.weight_output_margin = 0.1;
    // P, J and W read the detector's landmarks in the aligned crop besides the embedding
    // (the rig's calibrated landmarks on synthetic rows), when the head has a marker
    // calibration (the regress stage turns it off for the template head). Stage 3 puts twice
    // the synthetic rows' noise (regressor_landmark_input_noise below) on the real rows'
    // landmarks, so that the landmark solver's pseudo-labels, which follow the detector's
    // frame-to-frame noise, do not teach the MLPs to follow it. On two avatar clips, seeds 1
    // and 2, jawOpen MAE 0.054-0.062 / 0.066-0.069 -> 0.044-0.052 / 0.051-0.056; still-face
    // weight jitter 0.008 -> 0.009 (0.028 with exact landmarks) (docs/PERFORMANCE.md,
    // session 21).
    o.landmark_inputs = true;
    o.real_landmark_input_noise_scale = 2;
    return o;
  }();
  // The stage-3 real hinge weight instead, when the synthetic landmark labels are calibrated
  // to the detector (an avatar with a texture): with both label sets in one definition the
  // strong hinge is no longer needed against their disagreement, and 1x gave the lowest
  // held-out landmark error of 1, 3, 10, 20, 50 and 200x on an avatar's synthetic clip
  // (docs/PERFORMANCE.md, "calibrated labels").
  double calibrated_real_landmark_weight = 1.0;
  // With regressor.landmark_inputs and a marker calibration that measured the detector's
  // error per landmark: the synthetic rows' landmark inputs get Gaussian noise of this many
  // times that error in training (RegressorOptions::landmark_input_noise_iod). 0: exact.
  // 1 against 0: held-out landmark error lower in 3 of 4 runs, jawOpen within the seeds'
  // spread (docs/PERFORMANCE.md, session 21).
  double regressor_landmark_input_noise = 1;
  // Stage 3's pseudo-labels on the real frames: the head pose is the landmark solver's fit
  // either way (only frames it explains are labelled); the 52 weights are the fit's too
  // (kLandmarkFit) or those of a model learned from textured renders of the head
  // (kLandmarkModel, LandmarkLabelModel: the landmarks alone -> the weights). The learned
  // model needs an avatar (a texture to render and the detector's calibrated error); the
  // template head keeps the fit.
  enum class PseudoLabels { kLandmarkFit, kLandmarkModel };
  PseudoLabels regressor_pseudo_labels = PseudoLabels::kLandmarkModel;
  LandmarkLabelModelOptions label_model;
  // With the learned pseudo-label model (kLandmarkModel): P, J and W also read its 52 weights
  // for the frame's landmarks (on synthetic rows, for their calibrated landmark labels;
  // RegressorOptions::shared_statistics_columns keeps them on the synthetic statistics), and
  // the model is stored with the regressor (regress/label_model.bin) for the solve stage.
  // Without them the regressor learnt its trained frames' labels by heart and read the jaw
  // of the frames it never saw 1.3-1.7x worse than those labels. On two avatar clips, seeds
  // 1-3, jawOpen MAE 0.0411-0.0447 / 0.0487-0.0528 -> 0.0389-0.0406 / 0.0463-0.0514, the
  // held-out frames' 0.058-0.077 -> 0.040-0.062, and a real clip's held-out landmark error
  // 0.0598 -> 0.0575 IOD (docs/PERFORMANCE.md, session 24). false: the embedding and the
  // landmarks alone.
  bool regressor_reads_label_model = true;
  // With regressor_reads_label_model and the regressor's landmark inputs: in training, the
  // label model's columns of each batch are recomputed from the batch's noised landmark
  // inputs (RegressorOptions::shared_columns_of_landmarks), so the MLPs learn that they
  // carry the detector's noise as the landmarks do. Computed once from the exact landmarks
  // (session 24) they were the one exact input and the MLPs followed them: on a still face
  // the weights changed 0.041 per frame, as much as the label model's own (0.013 before
  // session 24), and the head angle 0.29-0.32° (0.17°). With this alone the jitter is back
  // to 0.014 / 0.15-0.18°, and the jaw to where it was before session 24; with the blend
  // below both are between (docs/PERFORMANCE.md, session 25).
  bool label_model_reads_noised_landmarks = true;
  // With regressor_reads_label_model: the regressor solver's 52 weights are moved this
  // fraction of the way toward the label model's for the frame (an average of the two
  // models, BlendWithLabelModelWeights); the pose, and the regressor's landmarks the head is
  // placed by, stay the regressor's. In [0, 1]; 0: the regressor's weights alone
  // (MotionOptions.label_model_blend overrides it per job). The MLPs trained as above read
  // the jaw with the least jitter, the label model alone with the least error (jawOpen
  // 0.039 / 0.045 on two avatar clips, still-face weight jitter 0.041); halfway, jawOpen
  // 0.040-0.049 in all six clip-seed runs measured (0.043-0.056 for the MLPs alone) at a
  // still-face jitter of 0.026-0.027 per frame (docs/PERFORMANCE.md, session 25).
  double label_model_blend = 0.5;
  // The regressor reads [E(D_S(E(I))), E(I)] instead of METHOD.md §9's E(D_S(E(I))) alone
  // (the chain computes E(I) anyway; the solve reads the kind off the trained regressor).
  // The swap's embedding hardly carries the jaw (R² 0.25 on synthetic samples, the single
  // pass 0.69): with the real statistics above, jawOpen 0.156 / 0.193 -> 0.066 / 0.064 on
  // two avatar clips (docs/PERFORMANCE.md, session 13).
  bool regressor_reads_input_latent = true;
  // The regressor's chain E, D_S, E runs D_S (and, with int8.quantize_encoder, E) in int8
  // (deepfake::DeepfakeModel::Int8): the regress stage calibrates it on the frames and
  // synthetic samples, trains on its embeddings and stores the calibration
  // (regress/int8_calibration.json), with which the solve stage runs the same chain.
  // MotionOptions.regressor_precision overrides it per job. On two avatar clips, pose /
  // jawOpen 0.77° / 0.066 and 1.21° / 0.064 in float, 0.83° / 0.063 and 0.91° / 0.064 in
  // int8, at 1.5-2.1x the chain's frames/s (docs/PERFORMANCE.md, session 16).
  bool regressor_int8 = true;
  deepfake::Int8Options int8;
  // The regressor's chain runs this many batches at once, each stream one torch thread
  // (SegmentationEmbeddings); 0: one per core. On the 2-vCPU VM two streams ran the 128²
  // int8 chain at a median 28.9 frames/s over ten runs where one two-threaded chain ran at
  // 26.8, and 64² at 121 against 99 over five (regress_chain_bench, docs/PERFORMANCE.md,
  // session 18). 1: one chain on all cores.
  int chain_streams = 0;
  // Pseudo-labels for stage 3 (regressor.real_label_weight > 0): the landmark solver's pose
  // and weights on the training frames whose fit RMS is at most this (fraction of the IOD).
  double real_label_max_rms_iod = 0.1;
  // Every this many usable frames one is kept out of the regressor's training; the solve
  // report gives the landmark error on those frames separately (<= 1: none held out).
  int regress_holdout_every = 10;
};

// Whether the usable_index-th usable frame is held out of the regressor's training.
bool IsRegressHeldOut(int usable_index, int every);

// The job's solver name with the default applied ("regressor").
std::string EffectiveSolver(const v1::StageRequest& request);
// The landmark term's weight for inverse rendering: the request's
// MotionOptions.inverse_rendering_landmark_weight (0: options' default; -1: none, 0 returned).
// Whether the regress stage trains on the int8 chain: the request's
// MotionOptions.regressor_precision ("int8", "float"; "" = options.regressor_int8).
bool RegressorInt8(const MotionStageOptions& options, const v1::StageRequest& request);
double InverseRenderingLandmarkWeight(const MotionStageOptions& options,
                                      const v1::StageRequest& request);
// The regressor solver's blend toward the label model (BlendWithLabelModelWeights): the
// request's MotionOptions.label_model_blend (0: options.label_model_blend; -1: none, 0
// returned).
double LabelModelBlend(const MotionStageOptions& options, const v1::StageRequest& request);
// Whether this build can run the named solver.
bool SolverAvailable(const std::string& solver);

// options.landmark_fit with the head's marker calibration (options.marker_calibration, its
// render count overridden by the request's MotionOptions.marker_calibration_renders) when
// the head has a texture; *report gets what was done. A calibration that cannot run (dlib
// finds no face in the renders) falls back to the plain markers, noted in the report;
// CANCELLED when the stage is cancelled.
absl::StatusOr<fit::ExpressionFitOptions> LandmarkFitOptionsFor(const MotionStageOptions& options,
                                                               const StageContext& ctx,
                                                               const MotionHead& head,
                                                               nlohmann::json* report);

// The calibration alone (all zero where none applies), as LandmarkFitOptionsFor makes it:
// the regress stage labels its synthetic landmarks with it.
absl::StatusOr<fit::MarkerCalibration> MarkerCalibrationFor(const MotionStageOptions& options,
                                                            const StageContext& ctx,
                                                            const MotionHead& head,
                                                            nlohmann::json* report);

// A stage's calibration table for the stages after it: "<output_prefix>marker_calibration.txt"
// as output "marker_calibration" (nothing for an all-zero table). Call after the stage has
// cleared its output prefix.
absl::Status PutMarkerCalibration(const StageContext& ctx, const fit::MarkerCalibration& table,
                                  StageResult* result);
// The table an earlier stage stored under input `input` ("refine.marker_calibration"), or
// nullopt when that stage stored none.
absl::StatusOr<std::optional<fit::MarkerCalibration>> GetMarkerCalibration(
    const StageContext& ctx, const std::string& input);

void RegisterMotionStages(const MotionStageOptions& options, StageRegistry* registry);

absl::StatusOr<StageResult> RunSynthDatasetStage(const MotionStageOptions& options,
                                                 const StageContext& context);
absl::StatusOr<StageResult> RunRefineStage(const MotionStageOptions& options,
                                           const StageContext& context);
absl::StatusOr<StageResult> RunRegressStage(const MotionStageOptions& options,
                                            const StageContext& context);
absl::StatusOr<StageResult> RunSolveStage(const MotionStageOptions& options,
                                          const StageContext& context);
absl::StatusOr<StageResult> RunMotionExportStage(const MotionStageOptions& options,
                                                 const StageContext& context);

}  // namespace avatar

#endif  // AVATAR_SERVICES_MOTION_MOTION_STAGES_H_

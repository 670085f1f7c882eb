#include "services/motion/motion_stages.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/deepfake/model.h"
#include "common/face/aligned_crop.h"
#include "common/face/head_face_template.h"
#include "common/fit/rigid_fit.h"
#include "common/media/frame_manifest.h"
#include "common/motion/motion_metrics.h"
#include "common/motion/performance.h"
#include "common/motion/temporal_filter.h"
#include "common/motion/segset_dataset.h"
#include "common/render/renderer.h"
#include "common/util/status_macros.h"
#include "common/util/torch_cpu_cache.h"
#include "services/motion/motion_head.h"
#include "services/motion/regress_data.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

using nlohmann::json;

// The one video of a TrackMotion job and its frame manifest.
absl::StatusOr<media::FrameManifest> JobManifest(const StageContext& ctx) {
  std::map<std::string, std::string> manifests = ctx.InputsWithPrefix("ingest.manifest.");
  if (manifests.size() != 1) {
    return absl::FailedPreconditionError(absl::StrCat("motion capture tracks one video; the job has ",
                                                      manifests.size()));
  }
  const std::string& key = manifests.begin()->second;
  return media::ReadFrameManifest(ctx.store, key.substr(0, key.rfind('/')));
}

double ClipFps(const media::FrameManifest& m) {
  std::vector<double> dt;
  for (size_t i = 1; i < m.frames.size(); ++i) dt.push_back(m.frames[i].timestamp_s - m.frames[i - 1].timestamp_s);
  if (dt.empty()) return 30.0;
  std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
  const double median = dt[dt.size() / 2];
  return median > 1e-4 ? std::clamp(1.0 / median, 1.0, 240.0) : 30.0;
}

bool FaceUsable(const json& frame) {
  if (!frame.contains("landmarks") || frame["landmarks"].size() != 68) return false;
  const std::string dropped = frame.value("dropped", "");
  return dropped != "no_face" && dropped != "landmarks_unstable" && dropped != "multiple_faces";
}

// The crop's camera: the fitter's lens on the frame, composed with the crop similarity
// (x_crop = A x_frame + b, A = s R): focal s f, principal point A c + b, and the camera
// turned about its axis by R. World = the frontal parent frame of the performance pose.
render::Camera CropCamera(const cv::Mat& frame, const face::Similarity2d& image_from_crop,
                          int crop_px, double fov_x_deg) {
  const render::Camera full = render::Camera::FromFov(frame.cols, frame.rows, fov_x_deg,
                                                      Eigen::Isometry3d::Identity());
  const face::Similarity2d crop_from_image = face::Invert(image_from_crop);
  const Eigen::Matrix2d a = crop_from_image.leftCols<2>();
  const double s = std::sqrt(std::abs(a.determinant()));
  render::Camera cam = full;
  cam.width = cam.height = crop_px;
  cam.fx = full.fx * s;
  cam.fy = full.fy * s;
  const Eigen::Vector2d c = a * Eigen::Vector2d(full.cx, full.cy) + crop_from_image.col(2);
  cam.cx = c.x();
  cam.cy = c.y();
  Eigen::Matrix3d r3 = Eigen::Matrix3d::Identity();
  r3.topLeftCorner<2, 2>() = a / s;
  cam.cam_from_world = Eigen::Isometry3d::Identity();
  cam.cam_from_world.linear() = r3 * Eigen::Vector3d(1, -1, -1).asDiagonal();
  return cam;
}

// Inverse rendering's landmark term for one frame: the landmark solve's markers (its picked
// jaw line) with its marker calibration, pulled toward the detected landmarks in the crop's
// pixels, normalised by their inter-ocular distance there, and weighted by the detector's
// noise as the landmark fit weights them (ExpressionFitOptions::weight_by_detector_noise).
diffrender::LandmarkAnchor CropLandmarkAnchor(const fit::ExpressionFitOptions& fit_options,
                                              const fit::ExpressionFit& fitted,
                                              const fit::Landmarks68& landmarks,
                                              const face::Similarity2d& image_from_crop,
                                              double weight, bool with_prior) {
  const fit::Landmarks68 in_crop = face::LandmarksInCrop(landmarks, image_from_crop);
  diffrender::LandmarkAnchor anchor;
  anchor.weight = weight;
  if (with_prior) {
    anchor.prior = fit_options.PriorPerShape();
    anchor.l1_prior = fit_options.l1_prior;
  }
  anchor.scale_px = std::max(1e-6, fit::InterOcularPx(in_crop));
  const bool calibrated = !fit_options.calibration.IsZero();
  const fit::LandmarkWeights68 noise_weight = fit_options.weight_by_detector_noise
                                                  ? fit_options.calibration.LandmarkWeights()
                                                  : fit::EqualLandmarkWeights();
  for (int k : fit_options.rigid.landmarks) {
    anchor.markers.push_back(fitted.pose.markers[k]);
    anchor.target_px.push_back(in_crop[k]);
    anchor.marker_weight.push_back(noise_weight[k]);
    if (calibrated) {
      anchor.offset_constant.push_back(fit_options.calibration.constant[k]);
      anchor.offset_per_jaw_open.push_back(fit_options.calibration.per_jaw_open[k]);
    }
  }
  return anchor;
}

struct InverseRenderingFrame {
  diffrender::FrameSolve solve;  // its initial_render: the T_seg render at the landmark solve
  render::ImageF swap;           // the target D_S(E(crop)), RGB in [0, 1]
};

absl::StatusOr<InverseRenderingFrame> RefineByInverseRendering(
    const MotionStageOptions& options, const StageContext& ctx, const MotionHead& head,
    const deepfake::DeepfakeModel& model, const face::FaceTemplate& tmpl, const cv::Mat& frame,
    const fit::Landmarks68& landmarks, const fit::ExpressionFitOptions& fit_options,
    const fit::ExpressionFit& fitted, const motion::FrameSolve& start) {
  face::CropOptions co;
  co.size_px = model.options().resolution;
  ASSIGN_OR_RETURN(face::AlignedCrop crop, face::MakeAlignedCrop(frame, landmarks, tmpl, co));
  ASSIGN_OR_RETURN(std::vector<cv::Mat> seg, model.SwapToB({crop.image}));
  ASSIGN_OR_RETURN(render::ImageF target, diffrender::ImageFromBgr(seg[0]));
  const render::Camera cam = CropCamera(frame, crop.image_from_crop, co.size_px,
                                        options.landmark_fit.rigid.fov_x_deg);
  ASSIGN_OR_RETURN(auto solver, diffrender::InverseRenderer::Create(head.rig, head.mesh, cam,
                                                                    options.inverse_rendering));
  if (const double w = InverseRenderingLandmarkWeight(options, *ctx.request); w > 0) {
    RETURN_IF_ERROR(solver->SetLandmarkAnchor(
        CropLandmarkAnchor(fit_options, fitted, landmarks, crop.image_from_crop, w,
                           options.inverse_rendering_landmark_prior)));
  }
  const Eigen::VectorXf w0 = Eigen::Map<const Eigen::VectorXf>(start.weights.data(), start.weights.size());
  InverseRenderingFrame out;
  ASSIGN_OR_RETURN(out.solve,
                   solver->Solve(target, nullptr,
                                 diffrender::PoseFromDegrees(start.pitch_deg, start.yaw_deg,
                                                             start.roll_deg, start.translation_m),
                                 w0));
  out.swap = std::move(target);
  return out;
}

void ApplyInverseRendering(const diffrender::FrameSolve& ir, motion::FrameSolve* fs) {
  constexpr double kRadToDeg = 180.0 / M_PI;
  fs->pitch_deg = ir.pose[0] * kRadToDeg;
  fs->yaw_deg = ir.pose[1] * kRadToDeg;
  fs->roll_deg = ir.pose[2] * kRadToDeg;
  fs->translation_m = ir.pose.tail<3>();
  for (int k = 0; k < static_cast<int>(fs->weights.size()); ++k) {
    fs->weights[k] = std::clamp(ir.weights[k], 0.0f, 1.0f);
  }
}

// The solve stage's outputs: performance.json and report.json (`report` plus the fields
// every solver shares).
// `calibration`: the landmark fitter's marker calibration when the solve used one (null
// otherwise); the report then also gives the landmark metric with the calibrated markers.
absl::StatusOr<StageResult> WriteSolve(const MotionStageOptions& options, const StageContext& ctx,
                                       const MotionHead& head, const media::FrameManifest& manifest,
                                       motion::Performance perf, json report,
                                       const fit::MarkerCalibration* calibration = nullptr) {
  const double smoothing = ctx.request->motion_options().temporal_smoothing_frames();
  if (smoothing > 0) {
    RETURN_IF_ERROR(motion::SmoothPerformance(&perf, motion::TemporalFilterOptions::Uniform(smoothing)));
  }
  report["temporal_smoothing_frames"] = smoothing;
  // The same landmark metric for every solver: the solved head's 68 markers against the
  // detector's landmarks, over all face frames and over the frames the regressor never saw.
  ASSIGN_OR_RETURN(std::string frames_key, ctx.Input("analyze.frames"));
  ASSIGN_OR_RETURN(AnalysedFrameSet frames, ReadAnalysedFrames(ctx.store, frames_key));
  ASSIGN_OR_RETURN(motion::LandmarkReprojector reprojector,
                   motion::LandmarkReprojector::Create(head.mesh, head.rig));
  std::map<int, size_t> usable;
  for (size_t k = 0; k < frames.frames.size(); ++k) usable[frames.frames[k].frame] = k;
  double all_sum = 0, held_sum = 0, calibrated_sum = 0;
  int all_n = 0, held_n = 0, calibrated_n = 0;
  for (size_t i = 0; i < perf.frames.size() && i < manifest.frames.size(); ++i) {
    auto it = usable.find(manifest.frames[i].index);
    if (!perf.frames[i].face_found || it == usable.end()) continue;
    const AnalysedFrame& f = frames.frames[it->second];
    auto r = reprojector.Evaluate(perf.frames[i], f.width, f.height, options.landmark_fit.rigid.fov_x_deg,
                                  f.landmarks);
    if (!r.ok()) continue;  // e.g. a marker behind the camera: not a comparable frame
    all_sum += r->rms_iod;
    ++all_n;
    if (calibration != nullptr) {
      auto rc = reprojector.Evaluate(perf.frames[i], f.width, f.height,
                                     options.landmark_fit.rigid.fov_x_deg, f.landmarks,
                                     fit::AllLandmarks(), calibration);
      if (rc.ok()) {
        calibrated_sum += rc->rms_iod;
        ++calibrated_n;
      }
    }
    if (IsRegressHeldOut(static_cast<int>(it->second), options.regress_holdout_every)) {
      held_sum += r->rms_iod;
      ++held_n;
    }
  }
  report["landmark_rms_iod"] = all_n > 0 ? all_sum / all_n : 0.0;
  report["landmark_rms_iod_frames"] = all_n;
  // With the markers the fitter used (a calibrated solve explains the detector better than
  // the plain markers show).
  if (calibration != nullptr) {
    report["landmark_rms_iod_calibrated"] = calibrated_n > 0 ? calibrated_sum / calibrated_n : 0.0;
  }
  report["held_out_landmark_rms_iod"] = held_n > 0 ? held_sum / held_n : 0.0;
  report["held_out_frames"] = held_n;
  ASSIGN_OR_RETURN(std::string perf_json, motion::WritePerformanceJson(perf));
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string perf_key = ctx.output_prefix() + "performance.json";
  RETURN_IF_ERROR(ctx.store->Put(perf_key, perf_json).status());
  report["solver"] = perf.solver;
  report["fps"] = perf.fps;
  report["head"] = head.is_avatar ? "avatar" : "template";
  const std::string report_key = ctx.output_prefix() + "report.json";
  RETURN_IF_ERROR(PutJson(ctx.store, report_key, report));
  StageResult result;
  result.outputs["performance"] = perf_key;
  result.AddArtifact("solve/report.json", report_key, "application/json");
  return result;
}

// METHOD.md §9 inference for the whole clip: e = E(D_S(E(crop))) for every usable frame in
// batches, the regressor's MLPs, then each prediction placed in its frame.
absl::StatusOr<StageResult> SolveByRegressor(const MotionStageOptions& options,
                                             const StageContext& ctx) {
  ASSIGN_OR_RETURN(media::FrameManifest manifest, JobManifest(ctx));
  ASSIGN_OR_RETURN(std::string frames_key, ctx.Input("analyze.frames"));
  ASSIGN_OR_RETURN(AnalysedFrameSet frames, ReadAnalysedFrames(ctx.store, frames_key));
  ASSIGN_OR_RETURN(std::string model_key, ctx.Input("train.model"));
  const int streams = ChainStreams(options.chain_streams);
  ASSIGN_OR_RETURN(auto seg_model, deepfake::DeepfakeModel::Load(*ctx.store, model_key,
                                                                 ChainModelThreads(streams)));
  ASSIGN_OR_RETURN(std::string regressor_key, ctx.Input("regress.model"));
  ASSIGN_OR_RETURN(std::string regressor_bytes, ctx.store->Get(regressor_key));
  ASSIGN_OR_RETURN(auto regressor, regress::Regressor::FromBytes(regressor_bytes, options.regressor.num_threads));
  // The label model whose weights the regressor reads beside the embedding, when it does.
  std::unique_ptr<LandmarkLabelModel> label_model;
  if (auto key = ctx.Input("regress.label_model"); key.ok()) {
    ASSIGN_OR_RETURN(std::string bytes, ctx.store->Get(*key));
    ASSIGN_OR_RETURN(label_model, LandmarkLabelModel::FromBytes(bytes, options.regressor.num_threads));
  }
  const int label_columns = label_model != nullptr ? motion::kNumWeights : 0;
  const double blend = label_model != nullptr ? LabelModelBlend(options, *ctx.request) : 0.0;
  ASSIGN_OR_RETURN(const EmbeddingKind kind,
                   EmbeddingKindOf(regressor->embedding_dim() - label_columns, *seg_model));
  ASSIGN_OR_RETURN(MotionHead head, LoadMotionHead(ctx));
  // The regressor's landmarks are in the definition its labels used (the regress stage's
  // marker calibration, when it ran one): place the head against the same markers.
  ASSIGN_OR_RETURN(std::optional<fit::MarkerCalibration> stored,
                   GetMarkerCalibration(ctx, "regress.marker_calibration"));
  const fit::MarkerCalibration calibration = stored.value_or(fit::MarkerCalibration());
  ASSIGN_OR_RETURN(PredictionToFrame placer,
                   PredictionToFrame::Create(head.mesh, head.rig, options.landmark_fit.rigid.fov_x_deg,
                                             calibration));

  // Crops first (decoding PNGs is not part of the regressor's chain), then the timed chain.
  ASSIGN_OR_RETURN(std::vector<cv::Mat> crops, ReadFrameCrops(ctx.store, frames, ctx.cancel));
  ctx.Report(0.1, absl::StrCat(crops.size(), " aligned crops loaded"));
  // Batches of 32 with the torch CPU cache the binaries install (128²: 40 frames/s against 29
  // at batch 4; 64²: 143 against 135 at 16). Without it every batch's activations are fresh
  // mappings that page-fault in again, which grows with the batch (128², batch 32: 8 frames/s),
  // so about 64K pixels per batch then (128²: 4, 64²: 16). regress_chain_bench
  // [--torch_cpu_cache=0].
  const int res = seg_model->options().resolution;
  // The chain's precision is the trained regressor's: int8 when the regress stage trained it
  // on the int8 chain (and stored that chain's calibration), float otherwise.
  if (auto key = ctx.Input("regress.int8_calibration"); key.ok()) {
    ASSIGN_OR_RETURN(std::string text, ctx.store->Get(*key));
    ASSIGN_OR_RETURN(seg_model, seg_model->Int8FromCalibration(text));
  }
  const int kBatch = TorchCpuCacheInstalled() ? 32 : std::clamp(65536 / (res * res), 1, 32);
  std::vector<regress::Prediction> predictions;
  double chain_s = 0;
  // One batch per stream at a time, so progress and cancellation come between them.
  const size_t group = static_cast<size_t>(kBatch) * streams;
  for (size_t i = 0; i < crops.size(); i += group) {
    RETURN_IF_ERROR(ctx.cancel ? ctx.cancel->Check() : absl::OkStatus());
    const size_t end = std::min(crops.size(), i + group);
    std::vector<cv::Mat> batch(crops.begin() + i, crops.begin() + end);
    const auto t0 = std::chrono::steady_clock::now();
    ASSIGN_OR_RETURN(regress::Embeddings e,
                     SegmentationEmbeddings(*seg_model, batch, kBatch, kind, streams));
    // The detector's landmarks in each crop, read when the regressor was trained on them
    // (RegressorOptions::landmark_inputs; the regress stage's real rows have the same).
    std::vector<regress::NormalizedLandmarks> landmarks;
    if (regressor->reads_landmarks() || label_model != nullptr) {
      for (size_t k = i; k < end; ++k) {
        const AnalysedFrame& f = frames.frames[k];
        landmarks.push_back(CropLandmarks(f.landmarks, f.image_from_crop, crops[k].cols));
      }
    }
    if (label_model != nullptr) {
      ASSIGN_OR_RETURN(e, WithLabelModelWeights(*label_model, e, landmarks));
    }
    if (!regressor->reads_landmarks()) landmarks.clear();
    ASSIGN_OR_RETURN(std::vector<regress::Prediction> p, regressor->Predict(e, landmarks));
    if (label_model != nullptr && blend > 0) {
      RETURN_IF_ERROR(BlendWithLabelModelWeights(e, blend, &p));
    }
    chain_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    predictions.insert(predictions.end(), p.begin(), p.end());
    ctx.Report(0.1 + 0.85 * end / crops.size(),
               absl::StrFormat("regressed %d of %d frames", static_cast<int>(end),
                               static_cast<int>(crops.size())));
  }
  std::map<int, size_t> by_frame;
  for (size_t k = 0; k < frames.frames.size(); ++k) by_frame[frames.frames[k].frame] = k;
  motion::Performance perf;
  perf.fps = ClipFps(manifest);
  perf.solver = "regressor";
  int found = 0;
  for (const media::FrameEntry& fe : manifest.frames) {
    motion::FrameSolve fs;
    fs.time_s = fe.timestamp_s;
    auto it = by_frame.find(fe.index);
    if (it != by_frame.end()) {
      const AnalysedFrame& f = frames.frames[it->second];
      absl::Status st = placer.Convert(predictions[it->second], f.image_from_crop,
                                       crops[it->second].cols, fe.width, fe.height, &fs);
      if (st.ok()) {
        ++found;
      } else {
        fs = motion::FrameSolve();  // marked lost, not filled with a broken pose
        fs.time_s = fe.timestamp_s;
      }
    }
    perf.frames.push_back(fs);
  }
  if (found == 0) {
    return absl::FailedPreconditionError(absl::StrCat("no face to track in ", manifest.frames.size(), " frames"));
  }
  const double per_frame_ms = crops.empty() ? 0 : 1e3 * chain_s / crops.size();
  return WriteSolve(options, ctx, head, manifest, std::move(perf),
                    {{"frames", manifest.frames.size()},
                     {"frames_with_face", found},
                     {"regressor_chain_ms_per_frame", per_frame_ms},
                     {"regressor_chain_frames_per_s", per_frame_ms > 0 ? 1e3 / per_frame_ms : 0.0},
                     {"chain_batch", kBatch},
                     {"chain_streams", streams},
                     {"chain_precision", seg_model->is_int8() ? "int8" : "float"},
                     {"regressor_reads_landmarks", regressor->reads_landmarks()},
                     {"regressor_reads_label_model", label_model != nullptr},
                     {"label_model_blend", blend},
                     {"model_resolution", res},
                     {"marker_calibration", {{"applied", !calibration.IsZero()}}}});
}

}  // namespace

bool RegressorInt8(const MotionStageOptions& options, const v1::StageRequest& request) {
  const std::string& precision = request.motion_options().regressor_precision();
  if (precision.empty()) return options.regressor_int8;
  return precision == "int8";
}

double InverseRenderingLandmarkWeight(const MotionStageOptions& options,
                                      const v1::StageRequest& request) {
  const double requested = request.motion_options().inverse_rendering_landmark_weight();
  if (requested == 0) return options.inverse_rendering_landmark_weight;
  return std::max(0.0, requested);
}

double LabelModelBlend(const MotionStageOptions& options, const v1::StageRequest& request) {
  const double requested = request.motion_options().label_model_blend();
  if (requested == 0) return options.label_model_blend;
  return std::clamp(requested, 0.0, 1.0);
}

std::string EffectiveSolver(const v1::StageRequest& request) {
  const std::string& s = request.motion_options().solver();
  return s.empty() ? "regressor" : s;
}

bool SolverAvailable(const std::string& solver) {
  return solver == "landmarks" || solver == "inverse-rendering" || solver == "regressor";
}

absl::StatusOr<StageResult> RunSynthDatasetStage(const MotionStageOptions& options,
                                                 const StageContext& ctx) {
  const std::string solver = EffectiveSolver(*ctx.request);
  if (!SolverAvailable(solver)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "solver '", solver, "' not available in this build; use --solver=landmarks"));
  }
  StageResult result;
  if (solver == "landmarks") {
    // The landmark fitter needs no synthetic set (the segmentation deepfake solvers do).
    result.outputs["skipped"] = "solver=landmarks needs no synthetic segmentation set";
    ctx.Report(1.0, result.outputs["skipped"]);
    return result;
  }
  motion::RandomRigSetOptions so = options.synthetic;
  if (ctx.request->motion_options().synthetic_samples() > 0) {
    so.count = ctx.request->motion_options().synthetic_samples();
  }
  RETURN_IF_ERROR(so.Validate());
  ASSIGN_OR_RETURN(MotionHead head, LoadMotionHead(ctx));
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string prefix = ctx.output_prefix() + "dataset";
  auto progress = [&](double f, const std::string& m) { ctx.Report(f, m); };
  ASSIGN_OR_RETURN(ObjectInfo manifest, motion::WriteRandomRigSet(head.mesh, head.rig, so, ctx.store,
                                                                  prefix, ctx.cancel, progress));
  result.outputs["dataset"] = prefix;
  result.AddArtifact("synth-dataset/manifest.json", manifest.key, "application/json");
  return result;
}

absl::StatusOr<fit::MarkerCalibration> MarkerCalibrationFor(const MotionStageOptions& options,
                                                            const StageContext& ctx,
                                                            const MotionHead& head,
                                                            json* report) {
  HeadCalibrationOptions co = options.marker_calibration;
  const int requested = ctx.request->motion_options().marker_calibration_renders();
  if (requested != 0) co.renders = std::max(0, requested);
  const bool textured = !head.texture_image.empty();
  if (!textured || co.renders == 0) {
    *report = {{"applied", false},
               {"reason", textured ? "turned off (renders = 0)"
                                   : "the template head has no texture to render"}};
    return fit::MarkerCalibration();
  }
  auto texture = DecodeTexture(head.texture_image);
  if (!texture.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("the avatar's texture cannot be used: ", texture.status().message()));
  }
  fit::MarkerCalibrationReport rep;
  auto c = CalibrateHeadMarkers(head.mesh, head.rig, *texture, co, &rep, ctx.cancel);
  if (!c.ok() && c.status().code() != absl::StatusCode::kFailedPrecondition) return c.status();
  *report = {{"applied", c.ok()},
             {"renders", rep.samples},
             {"renders_with_face", rep.samples_used}};
  if (!c.ok()) {
    (*report)["reason"] = std::string(c.status().message());
    return fit::MarkerCalibration();
  }
  (*report)["rms_iod_before"] = rep.rms_iod_before;
  (*report)["rms_iod_after"] = rep.rms_iod_after;
  return *std::move(c);
}

absl::Status PutMarkerCalibration(const StageContext& ctx, const fit::MarkerCalibration& table,
                                  StageResult* result) {
  if (table.IsZero()) return absl::OkStatus();
  const std::string key = ctx.output_prefix() + "marker_calibration.txt";
  RETURN_IF_ERROR(ctx.store->Put(key, table.ToText()).status());
  result->outputs["marker_calibration"] = key;
  return absl::OkStatus();
}

absl::StatusOr<std::optional<fit::MarkerCalibration>> GetMarkerCalibration(
    const StageContext& ctx, const std::string& input) {
  auto key = ctx.Input(input);
  if (!key.ok()) return std::nullopt;
  ASSIGN_OR_RETURN(std::string text, ctx.store->Get(*key));
  ASSIGN_OR_RETURN(fit::MarkerCalibration table, fit::MarkerCalibration::FromText(text));
  return table;
}

absl::StatusOr<fit::ExpressionFitOptions> LandmarkFitOptionsFor(const MotionStageOptions& options,
                                                               const StageContext& ctx,
                                                               const MotionHead& head,
                                                               json* report) {
  fit::ExpressionFitOptions fo = options.landmark_fit;
  ASSIGN_OR_RETURN(fo.calibration, MarkerCalibrationFor(options, ctx, head, report));
  return fo;
}

absl::StatusOr<StageResult> RunSolveStage(const MotionStageOptions& options, const StageContext& ctx) {
  const std::string solver = EffectiveSolver(*ctx.request);
  if (!SolverAvailable(solver)) {
    return absl::FailedPreconditionError(absl::StrCat("solver '", solver, "' not available in this build"));
  }
  if (solver == "regressor") return SolveByRegressor(options, ctx);
  ASSIGN_OR_RETURN(media::FrameManifest manifest, JobManifest(ctx));
  ASSIGN_OR_RETURN(std::string analysis_key, ctx.Input("analyze.analysis"));
  ASSIGN_OR_RETURN(json analysis, GetJson(ctx.store, analysis_key));
  ASSIGN_OR_RETURN(MotionHead head, LoadMotionHead(ctx));
  ASSIGN_OR_RETURN(fit::ExpressionFitter fitter, fit::ExpressionFitter::Create(head.mesh, head.rig));
  json calibration_report;
  if (!head.texture_image.empty()) {
    ctx.Report(0.0, "calibrating the landmarks on renders of the avatar");
  }
  ASSIGN_OR_RETURN(const fit::ExpressionFitOptions fit_options,
                   LandmarkFitOptionsFor(options, ctx, head, &calibration_report));
  std::map<int, const json*> by_frame;
  for (const json& f : analysis.at("frames")) by_frame[f.value("frame", -1)] = &f;

  motion::Performance perf;
  perf.fps = ClipFps(manifest);
  perf.solver = "landmarks";
  // Inverse rendering (METHOD.md §8) refines each landmark solve against the segmentation
  // deepfake of the frame.
  std::unique_ptr<deepfake::DeepfakeModel> seg_model;
  std::unique_ptr<face::FaceTemplate> tmpl;
  if (solver == "inverse-rendering") {
    ASSIGN_OR_RETURN(std::string model_key, ctx.Input("train.model"));
    ASSIGN_OR_RETURN(seg_model, deepfake::DeepfakeModel::Load(*ctx.store, model_key));
    ASSIGN_OR_RETURN(face::FaceTemplate t, face::LoadHeadFaceTemplate());
    tmpl = std::make_unique<face::FaceTemplate>(std::move(t));
    perf.solver = "inverse-rendering";
  }
  double ir_loss_before = 0, ir_loss_after = 0;
  double ir_landmark_loss_before = 0, ir_landmark_loss_after = 0;
  motion::SwapFollowingMeter swap_meter;  // for the report's swap measure
  int ir_improved = 0;
  std::optional<Eigen::Isometry3d> last_pose;
  std::optional<Eigen::VectorXf> last_weights;
  int found = 0;
  double rms_sum = 0;
  const size_t n = manifest.frames.size();
  for (size_t i = 0; i < n; ++i) {
    RETURN_IF_ERROR(ctx.cancel ? ctx.cancel->Check() : absl::OkStatus());
    const media::FrameEntry& fe = manifest.frames[i];
    motion::FrameSolve fs;
    fs.time_s = fe.timestamp_s;
    auto it = by_frame.find(fe.index);
    if (it != by_frame.end() && FaceUsable(*it->second)) {
      fit::Landmarks68 lm;
      const json& pts = it->second->at("landmarks");
      for (int k = 0; k < 68; ++k) lm[k] = {pts[k][0].get<double>(), pts[k][1].get<double>()};
      auto fitted = fitter.Fit(lm, fe.width, fe.height, fit_options, last_pose, last_weights);
      if (fitted.ok()) {
        fs.face_found = true;
        PoseFromCamera(fitted->pose.camera.cam_from_world, &fs);
        RETURN_IF_ERROR(motion::SetWeights(fitted->weights, &fs));
        last_pose = fitted->pose.camera.cam_from_world;
        last_weights = fitted->weights;
        rms_sum += fitted->pose.rms_iod;
        ++found;
        if (seg_model != nullptr) {
          ASSIGN_OR_RETURN(cv::Mat frame, media::LoadFrame(ctx.store, fe));
          ASSIGN_OR_RETURN(InverseRenderingFrame irf,
                           RefineByInverseRendering(options, ctx, head, *seg_model, *tmpl, frame, lm,
                                                    fit_options, *fitted, fs));
          const diffrender::FrameSolve& ir = irf.solve;
          // Keep the landmark solve where inverse rendering did not lower its loss (image
          // term + landmark term); the report has the two terms apart.
          const bool improved = ir.final_loss < ir.initial_loss;
          if (improved) {
            ApplyInverseRendering(ir, &fs);
            ++ir_improved;
          }
          const double kept = improved ? ir.final_loss : ir.initial_loss;
          const double kept_landmark = improved ? ir.final_landmark_loss : ir.initial_landmark_loss;
          ir_loss_before += ir.initial_loss - ir.initial_landmark_loss;
          ir_landmark_loss_before += ir.initial_landmark_loss;
          ir_loss_after += kept - kept_landmark;
          ir_landmark_loss_after += kept_landmark;
          RETURN_IF_ERROR(swap_meter.Add(irf.swap, ir.initial_render));
        }
      }
    }
    if (!fs.face_found) {
      // The track restarts from scratch when the face comes back.
      last_pose.reset();
      last_weights.reset();
    }
    perf.frames.push_back(fs);
    if (i % 10 == 0 || i + 1 == n) {
      ctx.Report(static_cast<double>(i + 1) / n, absl::StrFormat("solved %d of %d frames (%d with a face)",
                                                              static_cast<int>(i + 1), static_cast<int>(n), found));
    }
  }
  if (found == 0) {
    return absl::FailedPreconditionError(absl::StrCat("no face to track in ", n, " frames"));
  }
  json swap_report = json::object();
  if (seg_model != nullptr) {  // every frame with a face went through inverse rendering
    ASSIGN_OR_RETURN(const motion::SwapFollowing sw, swap_meter.Result());
    swap_report = {{"frames", sw.frames},
                   {"swap_spread", sw.swap_spread},
                   {"start_render_spread", sw.render_spread},
                   {"swap_to_start_render_mse", sw.swap_to_render_mse},
                   {"swap_to_mean_swap_mse", sw.swap_to_mean_swap_mse}};
  }
  return WriteSolve(options, ctx, head, manifest, std::move(perf),
                    {{"frames", n},
                     {"frames_with_face", found},
                     {"mean_fit_rms_iod", rms_sum / found},
                     {"mean_seg_loss_before", seg_model ? ir_loss_before / found : 0.0},
                     {"mean_seg_loss_after", seg_model ? ir_loss_after / found : 0.0},
                     {"mean_landmark_loss_before", seg_model ? ir_landmark_loss_before / found : 0.0},
                     {"mean_landmark_loss_after", seg_model ? ir_landmark_loss_after / found : 0.0},
                     {"inverse_rendering_landmark_weight",
                      seg_model ? InverseRenderingLandmarkWeight(options, *ctx.request) : 0.0},
                     {"inverse_rendering_landmark_prior",
                      seg_model && options.inverse_rendering_landmark_prior ? fit_options.prior
                                                                            : 0.0},
                     {"frames_refined_by_inverse_rendering", ir_improved},
                     {"segmentation_swap", swap_report},
                     {"marker_calibration", calibration_report}},
                    fit_options.calibration.IsZero() ? nullptr : &fit_options.calibration);
}

absl::StatusOr<StageResult> RunMotionExportStage(const MotionStageOptions& options,
                                                 const StageContext& ctx) {
  ASSIGN_OR_RETURN(std::string perf_key, ctx.Input("solve.performance"));
  ASSIGN_OR_RETURN(std::string perf_json, ctx.store->Get(perf_key));
  ASSIGN_OR_RETURN(motion::Performance perf, motion::ReadPerformanceJson(perf_json));
  ASSIGN_OR_RETURN(MotionHead head, LoadMotionHead(ctx));
  ASSIGN_OR_RETURN(media::FrameManifest manifest, JobManifest(ctx));
  if (manifest.frames.size() != perf.frames.size()) {
    return absl::DataLossError("the solve does not match the video's frames");
  }
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string& out = ctx.output_prefix();
  StageResult result;

  ASSIGN_OR_RETURN(std::string glb, motion::AnimateAvatarGlb(head.glb, perf));
  RETURN_IF_ERROR(ctx.store->Put(out + "performance.glb", glb).status());
  result.AddArtifact("performance.glb", out + "performance.glb", "model/gltf-binary");
  ASSIGN_OR_RETURN(std::string csv, motion::WriteLiveLinkCsv(perf));
  RETURN_IF_ERROR(ctx.store->Put(out + "performance.csv", csv).status());
  result.AddArtifact("export/performance.csv", out + "performance.csv", "text/csv");
  RETURN_IF_ERROR(ctx.store->Put(out + "performance.json", perf_json).status());
  result.AddArtifact("export/performance.json", out + "performance.json", "application/json");
  ctx.Report(0.1, "performance.glb, CSV and JSON written");

  // Preview: input | segmentation contours of the solved head over the input | the avatar.
  motion::PreviewOptions popts = options.preview;
  popts.fps = std::min(perf.fps, options.preview_max_fps);
  const int step = std::max(1, static_cast<int>(std::lround(perf.fps / popts.fps)));
  popts.fps = perf.fps / step;
  const std::string video_path = ctx.scratch_dir + "/preview.mp4";
  ASSIGN_OR_RETURN(auto writer, motion::PreviewVideoWriter::Open(video_path, popts));
  render::Renderer renderer;
  render::RenderMesh rm;
  rm.uvs = head.mesh.uvs;
  rm.triangles = head.mesh.triangles;
  rm.triangle_region.resize(head.mesh.triangle_region.size());
  for (size_t t = 0; t < rm.triangle_region.size(); ++t) {
    rm.triangle_region[t] = static_cast<uint8_t>(head.mesh.triangle_region[t]);
  }
  render::RenderOptions ro;
  ro.supersampling = 1;
  ro.output_uv = false;
  ro.output_depth = false;
  ro.output_normals = false;
  ro.output_triangle_ids = false;
  fit::RigidFitOptions lens;  // the fitter's assumed lens
  Eigen::Matrix3Xf posed;
  render::RenderOutputs ren;
  for (size_t i = 0; i < perf.frames.size(); i += step) {
    RETURN_IF_ERROR(ctx.cancel ? ctx.cancel->Check() : absl::OkStatus());
    const motion::FrameSolve& fs = perf.frames[i];
    motion::PreviewFrame pf;
    ASSIGN_OR_RETURN(pf.input_bgr, media::LoadFrame(ctx.store, manifest.frames[i]));
    pf.face_found = fs.face_found;
    if (fs.face_found) {
      const double s = static_cast<double>(popts.panel_height) / pf.input_bgr.rows;
      render::Camera cam = render::Camera::FromFov(pf.input_bgr.cols, pf.input_bgr.rows,
                                                   lens.fov_x_deg, CameraFromPose(fs));
      cam.width = std::max(1, static_cast<int>(std::lround(cam.width * s)));
      cam.height = popts.panel_height;
      cam.fx *= s;
      cam.fy *= s;
      cam.cx = (cam.cx + 0.5) * s - 0.5;
      cam.cy = (cam.cy + 0.5) * s - 0.5;
      Eigen::VectorXf w = Eigen::Map<const Eigen::VectorXf>(fs.weights.data(), fs.weights.size());
      RETURN_IF_ERROR(rig::EvaluateRig(head.rig, w, &posed));
      rm.positions = posed;
      RETURN_IF_ERROR(renderer.Render(rm, cam, nullptr, nullptr, ro, {}, &ren));
      pf.labels = ren.labels;
      pf.avatar = ren.color;
    }
    RETURN_IF_ERROR(writer->Add(pf));
    ctx.Report(0.1 + 0.85 * (i + 1) / perf.frames.size(), "rendering the preview");
  }
  RETURN_IF_ERROR(writer->Close());
  std::ifstream f(video_path, std::ios::binary);
  std::stringstream bytes;
  bytes << f.rdbuf();
  RETURN_IF_ERROR(ctx.store->Put(out + "preview.mp4", bytes.str()).status());
  result.AddArtifact("export/preview.mp4", out + "preview.mp4", "video/mp4");
  return result;
}

void RegisterMotionStages(const MotionStageOptions& options, StageRegistry* registry) {
  auto add = [&](const char* name, absl::StatusOr<StageResult> (*fn)(const MotionStageOptions&,
                                                                      const StageContext&)) {
    // Free tensor blocks the stage's networks left in the torch CPU cache go back to the
    // system when it ends (the train stage does the same for training).
    registry->Register(name, std::make_unique<FunctionStage>(ReleasingTorchCpuCache(
                                 [options, fn](const StageContext& c) { return fn(options, c); })));
  };
  add("synth-dataset", &RunSynthDatasetStage);
  add("refine", &RunRefineStage);
  add("regress", &RunRegressStage);
  add("solve", &RunSolveStage);
  add("export", &RunMotionExportStage);
}

}  // namespace avatar

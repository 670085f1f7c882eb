// motion_rerun: re-runs the regressor's "regress" and "solve" stages of a finished
// TrackMotion job (regressor solver) with other regressor options (or, with --solver, the
// solve of another solver on the same data), on the job's own trained
// segmentation deepfake and synthetic set, so options can be compared without retraining
// the deepfake (the expensive part); or first retrains that deepfake with other training
// options (--retrain_steps). Prints the regress and solve reports and writes the solve's
// performance JSON to --out (compare it with `motion_eval compare`); with --probe_embeddings
// it prints instead how much pose and expression a linear model reads from the deepfake's
// latents of the synthetic set.
//
//   motion_rerun --data_dir=D --job=job_… [--tag=t] [--solver=S] [--stage3_steps=N]
//                [--stage1_steps=N] [--stage2_steps=N] [--real_landmark_weight=W]
//                [--real_label_weight=W [--real_label_max_rms_iod=R]]
//                [--regressor_reads_input_latent] [--standardize_real_separately]
//                [--weight_output_margin=M] [--regressor_seed=S] [--landmark_inputs=B]
//                [--landmark_input_noise=S] [--real_landmark_input_noise_scale=S]
//                [--real_embedding_noise=S] [--real_interpolation_fraction=F]
//                [--regressor_reads_label_model=0|1] [--label_model_blend=F]
//                [--label_model_reads_noised_landmarks=0|1]
//                [--pseudo_labels=model|fit] [--label_model_noise=S]
//                [--label_model_renders=N] [--label_model_seed=N] [--label_model_steps=N]
//                [--label_model_ensemble=N]
//                [--landmark_delta=D] [--avatar_key=KEY [--marker_calibration_renders=N]]
//                [--retrain_steps=N [--train_learning_rate=R] [--train_priority_weight=W]
//                 [--train_dssim_weight=W] [--train_batch_size=B]] [--train_model=KEY]
//                [--probe_embeddings] [--ir_landmark_weight=W] [--ir_landmark_prior=0|1]
//                [--ir_keep_best=0|1]
//                [--fit_prior=P] [--fit_jaw_open_prior=P] [--fit_l1_prior=P] [--fit_rounds=N]
//                [--fit_joint_pose=false]
//                [--fit_noise_weighting=false]
//                --out=performance.json
#include <cstdio>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/deepfake/model.h"
#include "common/motion/segset_dataset.h"
#include "common/objstore/fs_object_store.h"
#include "common/rig/arkit.h"
#include "common/util/status_macros.h"
#include "common/util/torch_cpu_cache.h"
#include "services/motion/fit_flags.h"
#include "services/motion/motion_stages.h"
#include "services/motion/regress_data.h"
#include "services/stage/stage_io.h"
#include "services/training/retrain_flags.h"
#include "services/training/training_stages.h"

ABSL_FLAG(std::string, data_dir, "", "the embedded server's data directory (required)");
ABSL_FLAG(std::string, job, "", "a finished TrackMotion job with the regressor solver (required)");
ABSL_FLAG(std::string, tenant, "default", "the job's tenant");
ABSL_FLAG(std::string, tag, "rerun", "outputs go under the job's rerun-<tag>/");
ABSL_FLAG(std::string, out, "", "where to write the solve's performance JSON (required)");
ABSL_FLAG(int, stage1_steps, -1, "override the regressor's stage-1 steps");
ABSL_FLAG(int, stage2_steps, -1, "override the regressor's stage-2 steps");
ABSL_FLAG(int, stage3_steps, -1, "override the regressor's stage-3 steps (0 = no real fine-tune)");
ABSL_FLAG(double, real_landmark_weight, -1,
          "override the stage-3 real hinge weight (with calibrated labels too)");
ABSL_FLAG(double, real_label_weight, -1,
          "override the stage-3 weight of the landmark solver's pseudo-labels on real frames "
          "(0 = off)");
ABSL_FLAG(bool, regressor_reads_input_latent, avatar::MotionStageOptions{}.regressor_reads_input_latent,
          "the regressor reads [E(D_S(E(I))), E(I)] instead of E(D_S(E(I)))");
ABSL_FLAG(bool, standardize_real_separately,
          avatar::MotionStageOptions{}.regressor.standardize_real_separately,
          "standardise the real embeddings by the real frames' own statistics "
          "(RegressorOptions::standardize_real_separately)");
ABSL_FLAG(int64_t, regressor_seed, -1,
          "override RegressorOptions::seed (the MLPs' initialisation and batches)");
ABSL_FLAG(double, weight_output_margin, -1,
          "override RegressorOptions::weight_output_margin (0 = METHOD.md's plain sigmoid)");
ABSL_FLAG(bool, landmark_inputs, avatar::MotionStageOptions{}.regressor.landmark_inputs,
          "the regressor's MLPs read the frame's landmarks besides the embedding "
          "(RegressorOptions::landmark_inputs)");
ABSL_FLAG(std::string, pseudo_labels, "model",
          "stage 3's pseudo-label weights: 'model' (MotionStageOptions::PseudoLabels::"
          "kLandmarkModel, the default) or 'fit' (the landmark solver's)");
ABSL_FLAG(double, label_model_noise, -1,
          "override LandmarkLabelModelOptions::input_noise (x the calibrated detector error)");
ABSL_FLAG(int, label_model_renders, -1, "override LandmarkLabelModelOptions::renders");
ABSL_FLAG(int, label_model_seed, -1, "override LandmarkLabelModelOptions::seed");
ABSL_FLAG(int, label_model_steps, -1, "override LandmarkLabelModelOptions::steps");
ABSL_FLAG(int, label_model_ensemble, -1, "override LandmarkLabelModelOptions::ensemble");
ABSL_FLAG(double, landmark_input_noise, -1,
          "override MotionStageOptions::regressor_landmark_input_noise (x the calibrated "
          "detector error on the synthetic rows' landmark inputs; 0 = exact)");
ABSL_FLAG(int, regressor_reads_label_model, -1,
          "1: the regressor reads the label model's weights beside the embedding "
          "(MotionStageOptions::regressor_reads_label_model), 0: not; < 0 keeps the default");
ABSL_FLAG(int, label_model_reads_noised_landmarks, -1,
          "1: training recomputes the label model's columns from each batch's noised landmarks "
          "(MotionStageOptions::label_model_reads_noised_landmarks), 0: not; < 0 keeps the "
          "default");
ABSL_FLAG(double, label_model_blend, -1,
          "override MotionStageOptions::label_model_blend (the fraction of the way the "
          "regressor's 52 weights move toward the label model's; solve stage)");
ABSL_FLAG(double, real_embedding_noise, -1,
          "override RegressorOptions::real_embedding_noise (stage 3's noise on the real rows' "
          "embedding columns, standardised units)");
ABSL_FLAG(double, real_interpolation_fraction, -1,
          "override RegressorOptions::real_interpolation_fraction (stage 3's blends of "
          "neighbouring labelled frames, fraction of the real batch)");
ABSL_FLAG(double, real_landmark_input_noise_scale, -1,
          "override RegressorOptions::real_landmark_input_noise_scale (stage 3's noise on the "
          "real rows' landmark inputs, x the synthetic rows')");
ABSL_FLAG(double, real_label_max_rms_iod, -1,
          "override the fit RMS / IOD above which a real frame gets no pseudo-label");
ABSL_FLAG(double, landmark_delta, -1, "override the hinge's delta (normalised crop units)");
ABSL_FLAG(std::string, avatar_key, "",
          "store key of the avatar GLB the job tracked with (e.g. tenants/default/jobs/"
          "job_…/export/avatar.glb); empty: the template head");
ABSL_FLAG(std::string, train_model, "",
          "store key of a segmentation deepfake to use instead of the job's (e.g. an earlier "
          "rerun's: tenants/default/jobs/job_…/rerun-<tag>/train/model.pt)");
ABSL_FLAG(std::string, solver, "regressor",
          "the solve to re-run: regressor (regress + solve), inverse-rendering or landmarks "
          "(solve only)");
ABSL_FLAG(bool, probe_embeddings, false,
          "instead of re-running: print how much of each label a linear model reads from the "
          "synthetic set's embeddings, single pass E(I) and the regressor's E(D_S(E(I))) "
          "(held-out ridge R^2), after the retraining if any, and stop");
ABSL_FLAG(bool, regressor_int8, avatar::MotionStageOptions{}.regressor_int8,
          "train and run the regressor on the int8 chain (MotionStageOptions::regressor_int8)");
ABSL_FLAG(bool, int8_encoder, avatar::deepfake::Int8Options{}.quantize_encoder,
          "int8: the encoder too (deepfake::Int8Options::quantize_encoder)");
ABSL_FLAG(bool, int8_reduce_range, avatar::deepfake::Int8Options{}.reduce_range,
          "int8: 7-bit activations (see deepfake::Int8Options)");
ABSL_FLAG(double, int8_range_percentile, avatar::deepfake::Int8Options{}.range_percentile,
          "int8: activation range percentile (see deepfake::Int8Options)");
ABSL_FLAG(std::string, regressor_from, "",
          "skip the regress stage and solve with the regressor (and its marker and int8 "
          "calibrations) of an earlier re-run, rerun-<this tag>/regress/");
ABSL_FLAG(double, ir_landmark_weight, -1,
          "with --solver=inverse-rendering: the landmark term's weight "
          "(MotionStageOptions.inverse_rendering_landmark_weight; 0: the image term alone; < 0 "
          "keeps the default)");
ABSL_FLAG(int, ir_landmark_prior, -1,
          "with --solver=inverse-rendering: 1 gives the landmark term the landmark fit's priors "
          "(MotionStageOptions.inverse_rendering_landmark_prior), 0 none; < 0 keeps the default");
ABSL_FLAG(int, ir_keep_best, -1,
          "with --solver=inverse-rendering: 1 returns the lowest-loss finest-level iterate "
          "(InverseRenderOptions.keep_best), 0 the last; < 0 keeps the default");
ABSL_FLAG(int, marker_calibration_renders, 0,
          "as MotionOptions.marker_calibration_renders (0 default, -1 off); needs --avatar_key");

namespace avatar {
namespace {

// Held-out R^2 of ridge regressions of each column of y on x (standardised columns + bias;
// every 4th row held out; per column the best of three ridge strengths on the held-out rows,
// so slightly optimistic). One factorisation per strength serves every column.
Eigen::VectorXd RidgeR2(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y) {
  std::vector<int> train, test;
  for (int i = 0; i < x.rows(); ++i) (i % 4 == 3 ? test : train).push_back(i);
  Eigen::MatrixXd a(train.size(), x.cols() + 1), t(test.size(), x.cols() + 1);
  Eigen::MatrixXd ya(train.size(), y.cols()), yt(test.size(), y.cols());
  for (size_t i = 0; i < train.size(); ++i) a.row(i) << x.row(train[i]), 1.0, ya.row(i) = y.row(train[i]);
  for (size_t i = 0; i < test.size(); ++i) t.row(i) << x.row(test[i]), 1.0, yt.row(i) = y.row(test[i]);
  const Eigen::RowVectorXd var =
      (yt.rowwise() - yt.colwise().mean()).array().square().colwise().mean();
  Eigen::VectorXd best = Eigen::VectorXd::Constant(y.cols(), -1e9);
  const Eigen::MatrixXd gram = a.transpose() * a, rhs = a.transpose() * ya;
  for (double lambda : {10.0, 100.0, 1000.0}) {
    Eigen::MatrixXd g = gram;
    g.diagonal().array() += lambda;
    const Eigen::MatrixXd err = t * g.ldlt().solve(rhs) - yt;
    for (int c = 0; c < y.cols(); ++c) {
      const double r2 = var(c) > 0 ? 1 - err.col(c).squaredNorm() / err.rows() / var(c) : 0.0;
      best(c) = std::max(best(c), r2);
    }
  }
  return best;
}

// The regress stage's calibration outputs the solve stage reads (as "regress.<name>"), and
// the files they are stored in.
constexpr std::pair<const char*, const char*> kRegressCalibrations[] = {
    {"marker_calibration", "marker_calibration.txt"},
    {"int8_calibration", "int8_calibration.json"},
    {"label_model", "label_model.bin"}};

Eigen::MatrixXd Standardised(const regress::Embeddings& e) {
  Eigen::MatrixXd x = e.cast<double>();
  x.rowwise() -= x.colwise().mean();
  const Eigen::RowVectorXd sd = (x.array().square().colwise().sum() / x.rows()).sqrt();
  const double floor = 0.01 * sd.mean() + 1e-12;
  for (int c = 0; c < x.cols(); ++c) x.col(c) /= std::max(sd(c), floor);
  return x;
}

// How much pose and expression the deepfake's latent keeps: R^2 of the synthetic set's
// labels from E(I) and from e = E(D_S(E(I))).
absl::StatusOr<nlohmann::json> ProbeEmbeddings(ObjectStore* store,
                                               const google::protobuf::Map<std::string, std::string>& in) {
  ASSIGN_OR_RETURN(auto model, deepfake::DeepfakeModel::Load(*store, in.at("train.model")));
  const std::string seg = in.count("refine.dataset") ? in.at("refine.dataset") : in.at("synth-dataset.dataset");
  ASSIGN_OR_RETURN(motion::SegSetDataset ds, motion::ReadSegSetManifest(store, seg));
  ASSIGN_OR_RETURN(auto aligned, AlignSegSet(store, ds, model->options().resolution));
  std::vector<cv::Mat> crops;
  Eigen::MatrixXd labels(aligned.size(), 3 + regress::kNumControls);
  for (size_t i = 0; i < aligned.size(); ++i) {
    crops.push_back(aligned[i].crop);
    const regress::SyntheticExample& l = aligned[i].label;
    labels.row(i) << l.pitch_deg, l.yaw_deg, l.roll_deg, l.weights.cast<double>().transpose();
  }
  ASSIGN_OR_RETURN(deepfake::Latents single, model->Encode(crops, 32));
  ASSIGN_OR_RETURN(regress::Embeddings twice, SegmentationEmbeddings(*model, crops));
  nlohmann::json out = {{"samples", aligned.size()}};
  for (const auto& [name, e] : {std::pair<const char*, regress::Embeddings>{"E(I)", single},
                                {"E(D_S(E(I)))", twice}}) {
    const Eigen::VectorXd r2 = RidgeR2(Standardised(e), labels);
    out[name] = {{"pitch", r2(0)},
                 {"yaw", r2(1)},
                 {"roll", r2(2)},
                 {"jawOpen", r2(3 + rig::kJawOpen)},
                 {"mean_of_52_weights", r2.tail(regress::kNumControls).mean()}};
  }
  return out;
}

absl::Status Run() {
  const std::string data_dir = absl::GetFlag(FLAGS_data_dir);
  const std::string job = absl::GetFlag(FLAGS_job);
  const std::string out_path = absl::GetFlag(FLAGS_out);
  if (data_dir.empty() || job.empty() || (out_path.empty() && !absl::GetFlag(FLAGS_probe_embeddings))) {
    return absl::InvalidArgumentError("--data_dir, --job and --out (or --probe_embeddings) are required");
  }
  const RetrainSettings retrain = RetrainSettingsFromFlags();
  ASSIGN_OR_RETURN(const TrainingStageOptions train_options, RetrainOptions(retrain));
  FsObjectStoreOptions fo;
  fo.root = data_dir + "/objects";
  ASSIGN_OR_RETURN(std::unique_ptr<ObjectStore> store, NewFsObjectStore(fo));
  const std::string jp = absl::StrCat("tenants/", absl::GetFlag(FLAGS_tenant), "/jobs/", job, "/");
  const std::string out = absl::StrCat(jp, "rerun-", absl::GetFlag(FLAGS_tag), "/");

  MotionStageOptions options;
  regress::RegressorOptions& ro = options.regressor;
  if (absl::GetFlag(FLAGS_stage1_steps) >= 0) ro.stage1_steps = absl::GetFlag(FLAGS_stage1_steps);
  if (absl::GetFlag(FLAGS_stage2_steps) >= 0) ro.stage2_steps = absl::GetFlag(FLAGS_stage2_steps);
  if (absl::GetFlag(FLAGS_stage3_steps) >= 0) ro.stage3_steps = absl::GetFlag(FLAGS_stage3_steps);
  if (absl::GetFlag(FLAGS_landmark_delta) >= 0) ro.landmark_delta = absl::GetFlag(FLAGS_landmark_delta);
  if (absl::GetFlag(FLAGS_real_landmark_weight) >= 0) {
    ro.real_landmark_weight = absl::GetFlag(FLAGS_real_landmark_weight);
    options.calibrated_real_landmark_weight = ro.real_landmark_weight;
  }
  if (absl::GetFlag(FLAGS_real_label_weight) >= 0) {
    ro.real_label_weight = absl::GetFlag(FLAGS_real_label_weight);
  }
  options.regressor_reads_input_latent = absl::GetFlag(FLAGS_regressor_reads_input_latent);
  ro.standardize_real_separately = absl::GetFlag(FLAGS_standardize_real_separately);
  if (absl::GetFlag(FLAGS_regressor_seed) >= 0) {
    ro.seed = static_cast<uint64_t>(absl::GetFlag(FLAGS_regressor_seed));
  }
  if (absl::GetFlag(FLAGS_weight_output_margin) >= 0) {
    ro.weight_output_margin = absl::GetFlag(FLAGS_weight_output_margin);
  }
  ro.landmark_inputs = absl::GetFlag(FLAGS_landmark_inputs);
  if (absl::GetFlag(FLAGS_regressor_reads_label_model) >= 0) {
    options.regressor_reads_label_model = absl::GetFlag(FLAGS_regressor_reads_label_model) > 0;
  }
  if (absl::GetFlag(FLAGS_label_model_reads_noised_landmarks) >= 0) {
    options.label_model_reads_noised_landmarks =
        absl::GetFlag(FLAGS_label_model_reads_noised_landmarks) > 0;
  }
  if (absl::GetFlag(FLAGS_label_model_blend) >= 0) {
    options.label_model_blend = absl::GetFlag(FLAGS_label_model_blend);
  }
  if (absl::GetFlag(FLAGS_real_embedding_noise) >= 0) {
    ro.real_embedding_noise = absl::GetFlag(FLAGS_real_embedding_noise);
  }
  if (absl::GetFlag(FLAGS_real_interpolation_fraction) >= 0) {
    ro.real_interpolation_fraction = absl::GetFlag(FLAGS_real_interpolation_fraction);
  }
  if (absl::GetFlag(FLAGS_real_landmark_input_noise_scale) >= 0) {
    ro.real_landmark_input_noise_scale = absl::GetFlag(FLAGS_real_landmark_input_noise_scale);
  }
  if (const std::string p = absl::GetFlag(FLAGS_pseudo_labels); p == "fit") {
    options.regressor_pseudo_labels = MotionStageOptions::PseudoLabels::kLandmarkFit;
  } else if (p == "model") {
    options.regressor_pseudo_labels = MotionStageOptions::PseudoLabels::kLandmarkModel;
  } else {
    return absl::InvalidArgumentError("--pseudo_labels must be 'model' or 'fit'");
  }
  if (absl::GetFlag(FLAGS_label_model_noise) >= 0) {
    options.label_model.input_noise = absl::GetFlag(FLAGS_label_model_noise);
  }
  if (absl::GetFlag(FLAGS_label_model_renders) >= 0) {
    options.label_model.renders = absl::GetFlag(FLAGS_label_model_renders);
  }
  if (absl::GetFlag(FLAGS_label_model_ensemble) >= 0) {
    options.label_model.ensemble = absl::GetFlag(FLAGS_label_model_ensemble);
  }
  if (absl::GetFlag(FLAGS_label_model_steps) >= 0) {
    options.label_model.steps = absl::GetFlag(FLAGS_label_model_steps);
  }
  if (absl::GetFlag(FLAGS_label_model_seed) >= 0) {
    options.label_model.seed = absl::GetFlag(FLAGS_label_model_seed);
  }
  if (absl::GetFlag(FLAGS_landmark_input_noise) >= 0) {
    options.regressor_landmark_input_noise = absl::GetFlag(FLAGS_landmark_input_noise);
  }
  if (absl::GetFlag(FLAGS_real_label_max_rms_iod) >= 0) {
    options.real_label_max_rms_iod = absl::GetFlag(FLAGS_real_label_max_rms_iod);
  }
  RETURN_IF_ERROR(ApplyFitFlags(&options.landmark_fit));
  if (absl::GetFlag(FLAGS_ir_landmark_weight) >= 0) {
    options.inverse_rendering_landmark_weight = absl::GetFlag(FLAGS_ir_landmark_weight);
  }
  if (absl::GetFlag(FLAGS_ir_landmark_prior) >= 0) {
    options.inverse_rendering_landmark_prior = absl::GetFlag(FLAGS_ir_landmark_prior) > 0;
  }
  if (absl::GetFlag(FLAGS_ir_keep_best) >= 0) {
    options.inverse_rendering.keep_best = absl::GetFlag(FLAGS_ir_keep_best) > 0;
  }

  // The stage inputs as the coordinator passes them, from the storage layout.
  v1::StageRequest request;
  request.set_kind(v1::TRACK_MOTION);
  const std::string solver = absl::GetFlag(FLAGS_solver);
  if (!SolverAvailable(solver)) {
    return absl::InvalidArgumentError(absl::StrCat("--solver=", solver, " is not a solver"));
  }
  request.mutable_motion_options()->set_solver(solver);
  request.mutable_motion_options()->set_marker_calibration_renders(
      absl::GetFlag(FLAGS_marker_calibration_renders));
  auto& in = *request.mutable_inputs();
  if (const std::string avatar = absl::GetFlag(FLAGS_avatar_key); !avatar.empty()) {
    RETURN_IF_ERROR(store->Stat(avatar).status());
    in["avatar"] = avatar;
  }
  ASSIGN_OR_RETURN(ListResult manifests, store->List(jp + "ingest/"));
  for (const ObjectInfo& o : manifests.objects) {
    if (!absl::EndsWith(o.key, "/manifest.json")) continue;
    const std::string vid = o.key.substr(jp.size() + 7, o.key.size() - jp.size() - 7 - 14);
    in["ingest.manifest." + vid] = o.key;
  }
  in["analyze.frames"] = jp + "analyze/frames.json";
  in["analyze.analysis"] = jp + "analyze/analysis.json";
  in["synth-dataset.dataset"] = jp + "synth-dataset/dataset";
  in["train.model"] = jp + "train/model.pt";
  if (const std::string model = absl::GetFlag(FLAGS_train_model); !model.empty()) {
    if (retrain.steps > 0) return absl::InvalidArgumentError("--train_model and --retrain_steps exclude each other");
    RETURN_IF_ERROR(store->Stat(model).status());
    in["train.model"] = model;
  }
  if (store->Stat(jp + "refine/dataset/manifest.json").ok()) in["refine.dataset"] = jp + "refine/dataset";
  StageContext ctx;
  ctx.request = &request;
  ctx.store = store.get();
  ctx.progress = [](double f, const std::string& m, double) {
    std::fprintf(stderr, "\r%3.0f%% %-70.70s", 100 * f, m.c_str());
  };
  if (retrain.steps > 0) {
    request.set_output_prefix(out + "train/");
    const auto t0 = absl::Now();
    ASSIGN_OR_RETURN(StageResult train, RunTrainStage(train_options, ctx));
    std::fprintf(stderr, "\nretrained %s steps in %.0f s\n", train.outputs.at("steps").c_str(),
                 absl::ToDoubleSeconds(absl::Now() - t0));
    in["train.model"] = train.outputs.at("model");
  }
  if (absl::GetFlag(FLAGS_probe_embeddings)) {
    ASSIGN_OR_RETURN(nlohmann::json probe, ProbeEmbeddings(store.get(), in));
    std::cout << nlohmann::json({{"probe", probe}, {"model", in["train.model"]}}).dump(1) << "\n";
    return absl::OkStatus();
  }
  nlohmann::json report;
  options.regressor_int8 = absl::GetFlag(FLAGS_regressor_int8);
  options.int8.reduce_range = absl::GetFlag(FLAGS_int8_reduce_range);
  options.int8.range_percentile = absl::GetFlag(FLAGS_int8_range_percentile);
  options.int8.quantize_encoder = absl::GetFlag(FLAGS_int8_encoder);
  if (const std::string from = absl::GetFlag(FLAGS_regressor_from);
      solver == "regressor" && !from.empty()) {
    const std::string prefix = absl::StrCat(jp, "rerun-", from, "/regress/");
    RETURN_IF_ERROR(store->Stat(prefix + "regressor.pt").status());
    in["regress.model"] = prefix + "regressor.pt";
    for (const auto& [name, file] : kRegressCalibrations) {
      if (store->Stat(prefix + file).ok()) in[absl::StrCat("regress.", name)] = prefix + file;
    }
  } else if (solver == "regressor") {
    request.set_output_prefix(out + "regress/");
    ASSIGN_OR_RETURN(StageResult regress, RunRegressStage(options, ctx));
    in["regress.model"] = regress.outputs.at("model");
    for (const auto& [name, file] : kRegressCalibrations) {
      if (auto it = regress.outputs.find(name); it != regress.outputs.end()) {
        in[absl::StrCat("regress.", name)] = it->second;
      }
    }
    ASSIGN_OR_RETURN(report["regress"], GetJson(store.get(), out + "regress/report.json"));
  }
  request.set_output_prefix(out + "solve/");
  ASSIGN_OR_RETURN(StageResult solve, RunSolveStage(options, ctx));
  std::fprintf(stderr, "\n");
  ASSIGN_OR_RETURN(std::string perf, store->Get(solve.outputs.at("performance")));
  std::ofstream(out_path, std::ios::binary) << perf;
  ASSIGN_OR_RETURN(report["solve"], GetJson(store.get(), out + "solve/report.json"));
  std::cout << report.dump(1) << "\n";
  return absl::OkStatus();
}

}  // namespace
}  // namespace avatar

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  avatar::InstallTorchCpuCache().IgnoreError();  // as avatard does
  absl::Status st = avatar::Run();
  if (!st.ok()) {
    std::cerr << st << "\n";
    return 1;
  }
  return 0;
}

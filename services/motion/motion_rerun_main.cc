// motion_rerun: re-runs the regressor's "regress" and "solve" stages of a finished
// TrackMotion job (regressor solver) with other regressor options, on the job's own trained
// segmentation deepfake and synthetic set, so options can be compared without retraining
// the deepfake (the expensive part). Prints the regress and solve reports; writes the
// solve's performance JSON to --out (compare it with `motion_eval compare`).
//
//   motion_rerun --data_dir=D --job=job_… [--tag=t] [--stage3_steps=N]
//                [--stage1_steps=N] [--stage2_steps=N] [--real_landmark_weight=W]
//                [--landmark_delta=D] [--avatar_key=KEY [--marker_calibration_renders=N]]
//                --out=performance.json
#include <cstdio>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/objstore/fs_object_store.h"
#include "common/util/status_macros.h"
#include "services/motion/motion_stages.h"
#include "services/stage/stage_io.h"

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
ABSL_FLAG(double, landmark_delta, -1, "override the hinge's delta (normalised crop units)");
ABSL_FLAG(std::string, avatar_key, "",
          "store key of the avatar GLB the job tracked with (e.g. tenants/default/jobs/"
          "job_…/export/avatar.glb); empty: the template head");
ABSL_FLAG(int, marker_calibration_renders, 0,
          "as MotionOptions.marker_calibration_renders (0 default, -1 off); needs --avatar_key");

namespace avatar {
namespace {

absl::Status Run() {
  const std::string data_dir = absl::GetFlag(FLAGS_data_dir);
  const std::string job = absl::GetFlag(FLAGS_job);
  const std::string out_path = absl::GetFlag(FLAGS_out);
  if (data_dir.empty() || job.empty() || out_path.empty()) {
    return absl::InvalidArgumentError("--data_dir, --job and --out are required");
  }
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

  // The stage inputs as the coordinator passes them, from the storage layout.
  v1::StageRequest request;
  request.set_kind(v1::TRACK_MOTION);
  request.mutable_motion_options()->set_solver("regressor");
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
  if (store->Stat(jp + "refine/dataset/manifest.json").ok()) in["refine.dataset"] = jp + "refine/dataset";
  StageContext ctx;
  ctx.request = &request;
  ctx.store = store.get();
  ctx.progress = [](double f, const std::string& m, double) {
    std::fprintf(stderr, "\r%3.0f%% %-70.70s", 100 * f, m.c_str());
  };
  request.set_output_prefix(out + "regress/");
  ASSIGN_OR_RETURN(StageResult regress, RunRegressStage(options, ctx));
  in["regress.model"] = regress.outputs.at("model");
  if (auto it = regress.outputs.find("marker_calibration"); it != regress.outputs.end()) {
    in["regress.marker_calibration"] = it->second;
  }
  request.set_output_prefix(out + "solve/");
  ASSIGN_OR_RETURN(StageResult solve, RunSolveStage(options, ctx));
  std::fprintf(stderr, "\n");
  ASSIGN_OR_RETURN(std::string perf, store->Get(solve.outputs.at("performance")));
  std::ofstream(out_path, std::ios::binary) << perf;
  ASSIGN_OR_RETURN(nlohmann::json rr, GetJson(store.get(), out + "regress/report.json"));
  ASSIGN_OR_RETURN(nlohmann::json sr, GetJson(store.get(), out + "solve/report.json"));
  std::cout << nlohmann::json({{"regress", rr}, {"solve", sr}}).dump(1) << "\n";
  return absl::OkStatus();
}

}  // namespace
}  // namespace avatar

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  absl::Status st = avatar::Run();
  if (!st.ok()) {
    std::cerr << st << "\n";
    return 1;
  }
  return 0;
}

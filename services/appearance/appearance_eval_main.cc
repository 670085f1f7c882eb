// appearance_eval: re-runs the texture and export stages of a finished CreateAvatar job with
// other texture options and prints the held-out evaluation (ours vs the no-deepfake
// baseline), so the texture settings can be compared on the same geometry, turntable, matches
// and trained model; or first re-trains the deepfake with other training settings
// (--retrain_steps). Reads <data_dir>/objects directly (stop the server first or use a copy);
// writes only under tenants/<tenant>/jobs/<job>/eval-<tag>/.
//
//   appearance_eval --data_dir=DIR --job=job_... [--head_confidence_on_face=1]
//                   [--texture_size=1024] [--face_views=20] [--tag=NAME]
//                   [--retrain_steps=N [--train_learning_rate=R] [--train_priority_weight=W]
//                    [--train_dssim_weight=W] [--train_batch_size=B]]
#include <cstdio>
#include <iostream>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/objstore/fs_object_store.h"
#include "common/util/status_macros.h"
#include "common/util/torch_cpu_cache.h"
#include "services/appearance/appearance_stages.h"
#include "services/stage/stage_io.h"
#include "services/training/training_stages.h"

ABSL_FLAG(std::string, data_dir, "", "data dir of the server that ran the job");
ABSL_FLAG(std::string, job, "", "a finished CreateAvatar job id");
ABSL_FLAG(std::string, tenant, "default", "tenant of the job");
ABSL_FLAG(std::string, tag, "eval", "output prefix tag (eval-<tag>)");
ABSL_FLAG(double, head_confidence_on_face, -1, "override (see TextureCaptureOptions)");
ABSL_FLAG(int, texture_size, 0, "override the texture size");
ABSL_FLAG(int, face_views, 0, "override the number of deepfake views");
ABSL_FLAG(double, max_radius_texels, 0, "override the gathering radius cap");
ABSL_FLAG(int, retrain_steps, 0,
          "> 0: first re-train the deepfake from scratch for this many steps (under "
          "eval-<tag>/train/, no wall cap) and texture with it instead of the job's");
ABSL_FLAG(double, train_learning_rate, -1, "with --retrain_steps: Adam learning rate");
ABSL_FLAG(double, train_priority_weight, -1,
          "with --retrain_steps: weight of the eyes-and-mouth priority L1");
ABSL_FLAG(double, train_dssim_weight, -1, "with --retrain_steps: DSSIM weight of the reconstruction");
ABSL_FLAG(int, train_batch_size, -1, "with --retrain_steps: batch per side");

namespace avatar {
namespace {

absl::Status Run() {
  const std::string data_dir = absl::GetFlag(FLAGS_data_dir);
  const std::string job = absl::GetFlag(FLAGS_job);
  if (data_dir.empty() || job.empty()) return absl::InvalidArgumentError("--data_dir and --job are required");
  FsObjectStoreOptions fo;
  fo.root = data_dir + "/objects";
  ASSIGN_OR_RETURN(std::unique_ptr<ObjectStore> store, NewFsObjectStore(fo));
  const std::string jp = absl::StrCat("tenants/", absl::GetFlag(FLAGS_tenant), "/jobs/", job, "/");
  const std::string out = absl::StrCat(jp, "eval-", absl::GetFlag(FLAGS_tag), "/");

  AppearanceStageOptions options;
  if (absl::GetFlag(FLAGS_head_confidence_on_face) >= 0) {
    options.texture.head_confidence_on_face = static_cast<float>(absl::GetFlag(FLAGS_head_confidence_on_face));
  }
  if (absl::GetFlag(FLAGS_texture_size) > 0) options.texture.texture_size = absl::GetFlag(FLAGS_texture_size);
  if (absl::GetFlag(FLAGS_face_views) > 0) options.texture.face_views = absl::GetFlag(FLAGS_face_views);
  if (absl::GetFlag(FLAGS_max_radius_texels) > 0) {
    options.texture.gather.max_radius_texels = static_cast<float>(absl::GetFlag(FLAGS_max_radius_texels));
  }

  RetrainSettings retrain;
  retrain.steps = absl::GetFlag(FLAGS_retrain_steps);
  retrain.learning_rate = absl::GetFlag(FLAGS_train_learning_rate);
  retrain.priority_weight = absl::GetFlag(FLAGS_train_priority_weight);
  retrain.dssim_weight = absl::GetFlag(FLAGS_train_dssim_weight);
  retrain.batch_size = absl::GetFlag(FLAGS_train_batch_size);
  ASSIGN_OR_RETURN(const TrainingStageOptions train_options, RetrainOptions(retrain));

  // The stage inputs as the coordinator passes them, from the storage layout.
  v1::StageRequest request;
  request.set_kind(v1::CREATE_AVATAR);
  auto& in = *request.mutable_inputs();
  in["analyze.frames"] = jp + "analyze/frames.json";
  in["geometry.positions"] = jp + "geometry/head.bin";
  in["turntable.dataset"] = jp + "turntable/dataset";
  in["curate.dataset"] = jp + "curate/curated.json";
  in["train.model"] = jp + "train/model.pt";
  StageContext ctx;
  ctx.request = &request;
  ctx.store = store.get();
  ctx.progress = [](double f, const std::string& m, double) {
    std::fprintf(stderr, "\r%3.0f%% %-70.70s", 100 * f, m.c_str());
  };
  if (retrain.steps > 0) {
    request.set_output_prefix(out + "train/");
    const absl::Time t0 = absl::Now();
    ASSIGN_OR_RETURN(StageResult train, RunTrainStage(train_options, ctx));
    std::fprintf(stderr, "\nretrained %s steps in %.0f s\n", train.outputs.at("steps").c_str(),
                 absl::ToDoubleSeconds(absl::Now() - t0));
    in["train.model"] = train.outputs.at("model");
  }
  request.set_output_prefix(out + "texture/");
  ASSIGN_OR_RETURN(StageResult tex, RunTextureStage(options, ctx));
  for (const auto& [k, v] : tex.outputs) in["texture." + k] = v;
  request.set_output_prefix(out + "export/");
  ASSIGN_OR_RETURN(StageResult exp, RunExportStage(options, ctx));
  std::fprintf(stderr, "\n");
  ASSIGN_OR_RETURN(nlohmann::json ev, GetJson(store.get(), exp.outputs.at("evaluation")));
  ASSIGN_OR_RETURN(nlohmann::json report, GetJson(store.get(), out + "texture/report.json"));
  ev.erase("frames");
  std::cout << nlohmann::json({{"texture", report}, {"evaluation", ev},
                               {"head_confidence_on_face", options.texture.head_confidence_on_face}})
                   .dump(1)
            << "\n";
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

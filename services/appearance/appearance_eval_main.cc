// appearance_eval: re-runs the texture and export stages of a finished CreateAvatar job with
// other texture options and prints the held-out evaluation (ours vs the no-deepfake
// baseline), so the texture settings can be compared on the same geometry, turntable, matches
// and trained model; or first re-trains the deepfake with other training settings
// (--retrain_steps). Reads <data_dir>/objects directly (stop the server first or use a copy);
// writes only under tenants/<tenant>/jobs/<job>/eval-<tag>/.
//
//   appearance_eval --data_dir=DIR --job=job_... [--head_confidence_on_face=1]
//                   [--texture_size=1024] [--face_views=20] [--gather_k=16] [--tag=NAME]
//                   [--retrain_steps=N [--train_learning_rate=R] [--train_priority_weight=W]
//                    [--train_dssim_weight=W] [--train_batch_size=B]]
//                   [--train_model=KEY] [--deepfake_reference]
#include <cstdio>
#include <iostream>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/deepfake/model.h"
#include "common/face/aligned_crop.h"
#include "common/face/head_face_template.h"
#include "common/objstore/fs_object_store.h"
#include "common/texture/texture_image.h"
#include "common/util/status_macros.h"
#include "common/util/torch_cpu_cache.h"
#include "services/appearance/appearance_stages.h"
#include "services/appearance/avatar_head.h"
#include "services/appearance/evaluation.h"
#include "services/stage/stage_io.h"
#include "services/training/retrain_flags.h"
#include "services/training/training_stages.h"

ABSL_FLAG(std::string, data_dir, "", "data dir of the server that ran the job");
ABSL_FLAG(std::string, job, "", "a finished CreateAvatar job id");
ABSL_FLAG(std::string, tenant, "default", "tenant of the job");
ABSL_FLAG(std::string, tag, "eval", "output prefix tag (eval-<tag>)");
ABSL_FLAG(double, head_confidence_on_face, -1, "override (see TextureCaptureOptions)");
ABSL_FLAG(int, texture_size, 0, "override the texture size");
ABSL_FLAG(int, face_views, 0, "override the number of deepfake views");
ABSL_FLAG(double, max_radius_texels, 0, "override the gathering radius cap");
ABSL_FLAG(int, gather_k, 0, "override the photons gathered per texel");
ABSL_FLAG(std::string, train_model, "",
          "texture with this deepfake model (object key) instead of the job's");
ABSL_FLAG(bool, deepfake_reference, false,
          "also score the deepfake's in-sample reference: the held-out frames with their face "
          "crop replaced by the network's reconstruction D_R(E(crop)), splatted like the "
          "in-sample reference");

namespace avatar {
namespace {

// The deepfake's ceiling on the scored frames. Ours splats D_R(E(render)), swaps of renders
// (they see only a render of the fitted head), which are not expected to come nearer a held-
// out frame than the network's reconstruction D_R(E(crop)) of that very frame (it sees the
// frame); splatting those reconstructions (composited into the frames) through the
// fitted poses, exactly like the in-sample reference, scores what a face texture from this
// network could reach at best. Printed with the baseline's score on the same frames (the
// pixel reference is the evaluation's in_sample_reference).
absl::StatusOr<nlohmann::json> DeepfakeReference(const AppearanceStageOptions& options,
                                                 const StageContext& ctx,
                                                 const std::string& baseline_key) {
  ASSIGN_OR_RETURN(head::HeadMesh head, LoadJobHead(ctx));
  ASSIGN_OR_RETURN(std::string model_key, ctx.Input("train.model"));
  ASSIGN_OR_RETURN(auto model, deepfake::DeepfakeModel::Load(*ctx.store, model_key));
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  ASSIGN_OR_RETURN(std::vector<RealView> frames, LoadHeldOutViews(ctx, options.evaluation.max_frames));
  if (frames.empty()) return absl::FailedPreconditionError("the job has no held-out frames");
  face::CropOptions crop_opts;
  crop_opts.size_px = model->options().resolution;
  std::vector<RealView> reconstructed;
  double crop_psnr = 0;
  for (const RealView& v : frames) {
    ASSIGN_OR_RETURN(face::AlignedCrop crop, face::MakeAlignedCrop(v.image, v.landmarks, tmpl, crop_opts));
    ASSIGN_OR_RETURN(deepfake::Latents z, model->Encode({crop.image}));
    ASSIGN_OR_RETURN(std::vector<cv::Mat> recon, model->DecodeA(z));
    crop_psnr += cv::PSNR(recon[0], crop.image);
    cv::Mat image_from_crop(2, 3, CV_64F);
    for (int r = 0; r < 2; ++r) {
      for (int c = 0; c < 3; ++c) image_from_crop.at<double>(r, c) = crop.image_from_crop(r, c);
    }
    cv::Mat warped, inside;
    cv::warpAffine(recon[0], warped, image_from_crop, v.image.size(), cv::INTER_LINEAR);
    cv::warpAffine(cv::Mat(recon[0].size(), CV_8U, cv::Scalar(255)), inside, image_from_crop,
                   v.image.size(), cv::INTER_NEAREST);
    cv::erode(inside, inside, cv::Mat());  // no interpolated border pixels
    RealView r = v;
    r.image = v.image.clone();
    warped.copyTo(r.image, inside);
    reconstructed.push_back(std::move(r));
  }
  ASSIGN_OR_RETURN(TextureCaptureOptions splatting, JobTextureOptions(options, ctx));
  ASSIGN_OR_RETURN(render::Texture network,
                   BuildReferenceTexture(head, reconstructed, options.evaluation, splatting));
  ASSIGN_OR_RETURN(cv::Mat baseline_bgr, GetImage(ctx.store, baseline_key));
  ASSIGN_OR_RETURN(render::Texture baseline, texture::TextureFromBgr8(baseline_bgr));
  ASSIGN_OR_RETURN(EvaluationResult ev,
                   EvaluateTextures(head, network, baseline, frames, options.evaluation));
  return nlohmann::json{{"frames", frames.size()},
                        {"reconstruction_crop_psnr_db", crop_psnr / frames.size()},
                        {"deepfake_reference_psnr_db", ev.mean_psnr_ours},
                        {"deepfake_reference_ssim", ev.mean_ssim_ours},
                        {"baseline_psnr_db", ev.mean_psnr_baseline},
                        {"baseline_ssim", ev.mean_ssim_baseline}};
}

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
  if (absl::GetFlag(FLAGS_gather_k) > 0) options.texture.gather.k = absl::GetFlag(FLAGS_gather_k);
  if (absl::GetFlag(FLAGS_max_radius_texels) > 0) {
    options.texture.gather.max_radius_texels = static_cast<float>(absl::GetFlag(FLAGS_max_radius_texels));
  }

  const RetrainSettings retrain = RetrainSettingsFromFlags();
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
  if (!absl::GetFlag(FLAGS_train_model).empty()) in["train.model"] = absl::GetFlag(FLAGS_train_model);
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
  nlohmann::json printed = {{"texture", report}, {"evaluation", ev},
                            {"head_confidence_on_face", options.texture.head_confidence_on_face}};
  if (absl::GetFlag(FLAGS_deepfake_reference)) {
    ASSIGN_OR_RETURN(printed["deepfake_reference"],
                     DeepfakeReference(options, ctx, tex.outputs.at("baseline")));
  }
  std::cout << printed.dump(1) << "\n";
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

#include "services/training/training_stages.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/deepfake/trainer.h"
#include "common/face/aligned_crop.h"
#include "common/face/head_face_template.h"
#include "common/motion/segset_dataset.h"
#include "common/render/turntable_dataset.h"
#include "common/util/status_macros.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

// A: the curated real crops (already similarity-aligned by their landmarks).
absl::StatusOr<std::vector<cv::Mat>> LoadRealCrops(ObjectStore* store, const std::string& key,
                                                   int resolution) {
  ASSIGN_OR_RETURN(std::string text, store->Get(key));
  nlohmann::json dataset = nlohmann::json::parse(text, nullptr, false);
  if (dataset.is_discarded() || !dataset.contains("items")) {
    return absl::DataLossError(absl::StrCat("curated dataset ", key, " is not valid JSON"));
  }
  std::vector<cv::Mat> out;
  for (const auto& item : dataset["items"]) {
    const std::string crop_key = item.value("crop_key", "");
    ASSIGN_OR_RETURN(cv::Mat img, GetImage(store, crop_key));
    cv::resize(img, img, cv::Size(resolution, resolution), 0, 0, cv::INTER_AREA);
    out.push_back(img);
  }
  return out;
}

// Synthetic images aligned exactly like the real crops (similarity to the same template by
// their projected landmarks), so both domains frame the face the same way.
struct SyntheticImage {
  std::string key;
  int index = 0;
  const std::vector<render::ProjectedLandmark>* landmarks = nullptr;
};
absl::StatusOr<std::vector<cv::Mat>> LoadAligned(ObjectStore* store,
                                                 const std::vector<SyntheticImage>& images,
                                                 int resolution) {
  // The template the analyze stage aligned the real crops to.
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  std::vector<cv::Mat> out;
  face::CropOptions crop;
  crop.size_px = resolution;
  for (const SyntheticImage& s : images) {
    ASSIGN_OR_RETURN(cv::Mat img, GetImage(store, s.key));
    if (s.landmarks->size() != face::kNumLandmarks) {
      return absl::DataLossError(absl::StrCat("synthetic sample ", s.index, " lacks 68 landmarks"));
    }
    face::Landmarks2d lm;
    for (int i = 0; i < face::kNumLandmarks; ++i) lm[i] = (*s.landmarks)[i].pixel.cast<double>();
    auto aligned = face::MakeAlignedCrop(img, lm, tmpl, crop);
    if (!aligned.ok()) return Annotate(aligned.status(), absl::StrCat("synthetic sample ", s.index));
    out.push_back(aligned->image);
  }
  return out;
}

// B of an avatar job: the turntable renders.
absl::StatusOr<std::vector<cv::Mat>> LoadRenders(ObjectStore* store, const std::string& prefix,
                                                 int resolution) {
  ASSIGN_OR_RETURN(render::TurntableDataset ds, render::ReadTurntableManifest(store, prefix));
  std::vector<SyntheticImage> images;
  for (const auto& s : ds.samples) images.push_back({s.color_key, s.index, &s.landmarks});
  return LoadAligned(store, images, resolution);
}

// B of a motion job: the random rig set's segmentation images (T_seg).
absl::StatusOr<std::vector<cv::Mat>> LoadSegmentations(ObjectStore* store,
                                                       const std::string& prefix, int resolution) {
  ASSIGN_OR_RETURN(motion::SegSetDataset ds, motion::ReadSegSetManifest(store, prefix));
  std::vector<SyntheticImage> images;
  for (const auto& s : ds.samples) images.push_back({s.segmentation_key, s.params.index, &s.landmarks});
  return LoadAligned(store, images, resolution);
}

// A of a motion job: every usable frame's aligned crop.
absl::StatusOr<std::vector<cv::Mat>> LoadFrameCrops(ObjectStore* store, const std::string& key,
                                                    int resolution) {
  ASSIGN_OR_RETURN(AnalysedFrameSet set, ReadAnalysedFrames(store, key));
  ASSIGN_OR_RETURN(std::vector<cv::Mat> out, ReadFrameCrops(store, set));
  for (cv::Mat& img : out) cv::resize(img, img, cv::Size(resolution, resolution), 0, 0, cv::INTER_AREA);
  return out;
}

}  // namespace

absl::StatusOr<StageResult> RunTrainStage(const TrainingStageOptions& options,
                                          const StageContext& ctx) {
  const bool motion = ctx.request->kind() == v1::TRACK_MOTION;
  if (motion && ctx.Input("synth-dataset.skipped").ok()) {
    // The landmark solver needs no segmentation deepfake.
    StageResult skipped;
    skipped.outputs["skipped"] = "no segmentation deepfake needed for this solver";
    return skipped;
  }
  const v1::AvatarOptions& ao = ctx.request->avatar_options();
  deepfake::TrainOptions topts;
  topts.model.resolution = ao.train_resolution() > 0 ? ao.train_resolution() : options.default_resolution;
  topts.max_steps = ao.train_steps() > 0 ? ao.train_steps() : options.default_steps;
  if (motion && ctx.request->motion_options().train_steps() > 0) {
    topts.max_steps = ctx.request->motion_options().train_steps();
  }
  topts.max_wall_s = options.max_wall_s;
  topts.checkpoint_every = options.checkpoint_every;
  topts.preview_every = options.preview_every;
  RETURN_IF_ERROR(topts.Validate());

  deepfake::TrainingData data;
  if (motion) {
    // Segmentation deepfake (METHOD.md §4.1): real frames <-> T_seg renders of the rig.
    ASSIGN_OR_RETURN(std::string frames_key, ctx.Input("analyze.frames"));
    ASSIGN_OR_RETURN(std::string segset_prefix, ctx.Input("synth-dataset.dataset"));
    ASSIGN_OR_RETURN(data.a, LoadFrameCrops(ctx.store, frames_key, topts.model.resolution));
    ASSIGN_OR_RETURN(data.b, LoadSegmentations(ctx.store, segset_prefix, topts.model.resolution));
  } else {
    ASSIGN_OR_RETURN(std::string curated_key, ctx.Input("curate.dataset"));
    ASSIGN_OR_RETURN(std::string turntable_prefix, ctx.Input("turntable.dataset"));
    ASSIGN_OR_RETURN(data.a, LoadRealCrops(ctx.store, curated_key, topts.model.resolution));
    ASSIGN_OR_RETURN(data.b, LoadRenders(ctx.store, turntable_prefix, topts.model.resolution));
  }
  if (data.a.empty() || data.b.empty()) {
    return absl::FailedPreconditionError(absl::StrCat("train needs real crops and renders; got ",
                                                      data.a.size(), " and ", data.b.size()));
  }
  ctx.Report(0, absl::StrCat("training on ", data.a.size(), " real crops and ", data.b.size(),
                             motion ? " segmentation renders" : " renders", " at ",
                             topts.model.resolution, "²"));

  deepfake::TrainerStorage storage;
  storage.store = ctx.store;
  storage.checkpoint_key = ctx.output_prefix() + "checkpoint.pt";
  storage.preview_prefix = ctx.output_prefix() + "previews";
  ASSIGN_OR_RETURN(auto trainer, deepfake::Trainer::Create(topts, data, storage));
  ASSIGN_OR_RETURN(bool resumed, trainer->ResumeFromStore());
  deepfake::RunCallbacks cb;
  cb.on_step = [&](const deepfake::TrainProgress& p) {
    ctx.Report(static_cast<double>(p.step) / std::max<int64_t>(1, p.max_steps),
               absl::StrFormat("step %d/%d  L1 A %.4f B %.4f  %.2f it/s%s", p.step, p.max_steps,
                               p.losses.recon_a, p.losses.recon_b, p.it_per_s,
                               resumed ? " (resumed)" : ""),
               p.eta_s);
  };
  ASSIGN_OR_RETURN(deepfake::TrainProgress done, trainer->Run(ctx.cancel, cb));
  RETURN_IF_ERROR(ctx.cancel ? ctx.cancel->Check() : absl::OkStatus());

  ASSIGN_OR_RETURN(std::string model, trainer->ExportModel());
  const std::string model_key = ctx.output_prefix() + "model.pt";
  RETURN_IF_ERROR(ctx.store->Put(model_key, model).status());
  ASSIGN_OR_RETURN(std::string preview, trainer->RenderPreviewPng());
  const std::string preview_key = ctx.output_prefix() + "preview.png";
  RETURN_IF_ERROR(ctx.store->Put(preview_key, preview).status());

  StageResult result;
  result.outputs["model"] = model_key;
  result.outputs["steps"] = absl::StrCat(done.step);
  result.AddArtifact("train/model.pt", model_key, "application/octet-stream");
  result.AddArtifact("train/preview.png", preview_key, "image/png");
  return result;
}

void RegisterTrainingStages(const TrainingStageOptions& options, StageRegistry* registry) {
  registry->Register("train", std::make_unique<FunctionStage>([options](const StageContext& c) {
                       return RunTrainStage(options, c);
                     }));
}

}  // namespace avatar

#include "services/training/training_stages.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/deepfake/trainer.h"
#include "common/face/aligned_crop.h"
#include "common/face/head_face_template.h"
#include "common/motion/segset_dataset.h"
#include "common/render/turntable_dataset.h"
#include "common/util/status_macros.h"
#include "common/util/torch_cpu_cache.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

// One side of the training data: images and, when the loss uses them, their eyes-and-mouth
// priority maps.
struct Side {
  bool with_priority = false;
  std::vector<cv::Mat> images;
  std::vector<cv::Mat> priority;
};

// A crop (any size) and its landmarks in the source image: the crop resized to the training
// resolution, and its priority map at the crop's own size (the trainer resizes it).
void AddCrop(const cv::Mat& crop, const face::Landmarks2d& image_px,
             const face::Similarity2d& image_from_crop, int resolution, Side* side) {
  if (side->with_priority) {
    side->priority.push_back(
        face::EyesMouthMask(face::LandmarksInCrop(image_px, image_from_crop), crop.cols));
  }
  cv::Mat img = crop;
  if (img.cols != resolution || img.rows != resolution) {
    cv::resize(crop, img, cv::Size(resolution, resolution), 0, 0, cv::INTER_AREA);
  }
  side->images.push_back(img);
}

// A: the curated real crops (already similarity-aligned by their landmarks).
absl::StatusOr<Side> LoadRealCrops(ObjectStore* store, const std::string& key, int resolution,
                                   bool priority) {
  ASSIGN_OR_RETURN(std::string text, store->Get(key));
  nlohmann::json dataset = nlohmann::json::parse(text, nullptr, false);
  if (dataset.is_discarded() || !dataset.contains("items")) {
    return absl::DataLossError(absl::StrCat("curated dataset ", key, " is not valid JSON"));
  }
  Side out{priority};
  for (const auto& item : dataset["items"]) {
    const std::string crop_key = item.value("crop_key", "");
    ASSIGN_OR_RETURN(cv::Mat img, GetImage(store, crop_key));
    face::Similarity2d image_from_crop = face::Similarity2d::Zero();
    face::Landmarks2d image_px{};
    if (!priority) {
      AddCrop(img, image_px, image_from_crop, resolution, &out);
      continue;
    }
    const auto& t = item.value("image_from_crop", nlohmann::json::array());
    const auto& lm = item.value("landmarks", nlohmann::json::array());
    if (t.size() != 6 || lm.size() != face::kNumLandmarks) {
      return absl::DataLossError(absl::StrCat("curated item ", crop_key,
                                              " lacks image_from_crop or 68 landmarks"));
    }
    for (int i = 0; i < 6; ++i) image_from_crop(i / 3, i % 3) = t[i].get<double>();
    for (int i = 0; i < face::kNumLandmarks; ++i) {
      image_px[i] = {lm[i][0].get<double>(), lm[i][1].get<double>()};
    }
    AddCrop(img, image_px, image_from_crop, resolution, &out);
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
absl::StatusOr<Side> LoadAligned(ObjectStore* store, const std::vector<SyntheticImage>& images,
                                 int resolution, bool priority) {
  // The template the analyze stage aligned the real crops to.
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  Side out{priority};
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
    AddCrop(aligned->image, lm, aligned->image_from_crop, resolution, &out);
  }
  return out;
}

// B of an avatar job: the turntable renders.
absl::StatusOr<Side> LoadRenders(ObjectStore* store, const std::string& prefix, int resolution,
                                 bool priority) {
  ASSIGN_OR_RETURN(render::TurntableDataset ds, render::ReadTurntableManifest(store, prefix));
  std::vector<SyntheticImage> images;
  for (const auto& s : ds.samples) images.push_back({s.color_key, s.index, &s.landmarks});
  return LoadAligned(store, images, resolution, priority);
}

// B of a motion job: the random rig set's segmentation images (T_seg).
absl::StatusOr<Side> LoadSegmentations(ObjectStore* store, const std::string& prefix,
                                       int resolution, bool priority) {
  ASSIGN_OR_RETURN(motion::SegSetDataset ds, motion::ReadSegSetManifest(store, prefix));
  std::vector<SyntheticImage> images;
  for (const auto& s : ds.samples) images.push_back({s.segmentation_key, s.params.index, &s.landmarks});
  return LoadAligned(store, images, resolution, priority);
}

// A of a motion job: every usable frame's aligned crop.
absl::StatusOr<Side> LoadFrameCrops(ObjectStore* store, const std::string& key, int resolution,
                                    bool priority) {
  ASSIGN_OR_RETURN(AnalysedFrameSet set, ReadAnalysedFrames(store, key));
  ASSIGN_OR_RETURN(std::vector<cv::Mat> crops, ReadFrameCrops(store, set));
  Side out{priority};
  for (size_t i = 0; i < crops.size(); ++i) {
    AddCrop(crops[i], set.frames[i].landmarks, set.frames[i].image_from_crop, resolution, &out);
  }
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
  deepfake::TrainOptions topts = options.base;
  topts.model.resolution = ao.train_resolution() > 0 ? ao.train_resolution() : options.default_resolution;
  topts.max_steps = ao.train_steps() > 0 ? ao.train_steps() : options.default_steps;
  if (motion && ctx.request->motion_options().train_steps() > 0) {
    topts.max_steps = ctx.request->motion_options().train_steps();
  }
  if (motion) topts.loss.priority_weight = options.motion_priority_weight;
  topts.max_wall_s = options.max_wall_s;
  topts.checkpoint_every = options.checkpoint_every;
  topts.preview_every = options.preview_every;
  RETURN_IF_ERROR(topts.Validate());

  Side a, b;
  const int res = topts.model.resolution;
  const bool priority = topts.loss.priority_weight > 0;
  if (motion) {
    // Segmentation deepfake (METHOD.md §4.1): real frames <-> T_seg renders of the rig.
    ASSIGN_OR_RETURN(std::string frames_key, ctx.Input("analyze.frames"));
    ASSIGN_OR_RETURN(std::string segset_prefix, ctx.Input("synth-dataset.dataset"));
    ASSIGN_OR_RETURN(a, LoadFrameCrops(ctx.store, frames_key, res, priority));
    ASSIGN_OR_RETURN(b, LoadSegmentations(ctx.store, segset_prefix, res, priority));
  } else {
    ASSIGN_OR_RETURN(std::string curated_key, ctx.Input("curate.dataset"));
    ASSIGN_OR_RETURN(std::string turntable_prefix, ctx.Input("turntable.dataset"));
    ASSIGN_OR_RETURN(a, LoadRealCrops(ctx.store, curated_key, res, priority));
    ASSIGN_OR_RETURN(b, LoadRenders(ctx.store, turntable_prefix, res, priority));
  }
  deepfake::TrainingData data;
  data.a = std::move(a.images);
  data.b = std::move(b.images);
  data.priority_a = std::move(a.priority);
  data.priority_b = std::move(b.priority);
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
  // Declared before the trainer, so it runs after the trainer's tensors went back to the
  // torch CPU cache: the training working set (0.5 GB at 64², 1.3 GB at 128²) is not kept
  // mapped through the stages that follow.
  absl::Cleanup release_cache = [] { ReleaseTorchCpuCache(); };
  ASSIGN_OR_RETURN(auto trainer, deepfake::Trainer::Create(topts, data, storage));
  ASSIGN_OR_RETURN(bool resumed, trainer->ResumeFromStore());
  deepfake::RunCallbacks cb;
  cb.on_step = [&](const deepfake::TrainProgress& p) {
    ctx.Report(static_cast<double>(p.step) / std::max<int64_t>(1, p.max_steps),
               absl::StrFormat("step %d/%d  loss A %.4f B %.4f  %.2f it/s%s", p.step, p.max_steps,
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

absl::StatusOr<TrainingStageOptions> RetrainOptions(const RetrainSettings& s) {
  const bool changes = s.learning_rate >= 0 || s.priority_weight >= 0 || s.dssim_weight >= 0 ||
                       s.batch_size >= 0;
  if (s.steps <= 0 && changes) {
    return absl::InvalidArgumentError("the training settings need a step count > 0 to retrain");
  }
  TrainingStageOptions o;
  o.default_steps = s.steps;
  o.max_wall_s = 0;
  if (s.learning_rate >= 0) o.base.learning_rate = s.learning_rate;
  if (s.priority_weight >= 0) o.base.loss.priority_weight = o.motion_priority_weight = s.priority_weight;
  if (s.dssim_weight >= 0) o.base.loss.recon_dssim_weight = s.dssim_weight;
  if (s.batch_size >= 0) o.base.batch_size = s.batch_size;
  if (s.steps > 0) {
    deepfake::TrainOptions check = o.base;
    check.max_steps = s.steps;
    RETURN_IF_ERROR(check.Validate());
  }
  return o;
}

void RegisterTrainingStages(const TrainingStageOptions& options, StageRegistry* registry) {
  registry->Register("train", std::make_unique<FunctionStage>([options](const StageContext& c) {
                       return RunTrainStage(options, c);
                     }));
}

}  // namespace avatar

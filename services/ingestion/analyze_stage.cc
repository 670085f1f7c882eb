#include "services/ingestion/analyze_stage.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/curation/tree_io.h"
#include "common/face/features.h"
#include "common/face/face_template.h"
#include "common/face/head_face_template.h"
#include "common/media/frame_manifest.h"
#include "common/util/status_macros.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

using nlohmann::json;

json LandmarksJson(const face::Landmarks2d& lm) {
  json a = json::array();
  for (const auto& p : lm) a.push_back({p.x(), p.y()});
  return a;
}

double Norm(const std::vector<float>& v) {
  double s = 0;
  for (float x : v) s += static_cast<double>(x) * x;
  return std::sqrt(s);
}

// Job overrides: 0 keeps the server default. Motion capture tracks whatever frames show a
// face (lost frames are marked, not fatal) and holds nothing out.
AnalyzeStageOptions Effective(AnalyzeStageOptions o, const v1::StageRequest& request) {
  if (request.kind() == v1::TRACK_MOTION) {
    o.min_usable_frames = 1;
    o.min_yaw_coverage_deg = 0;
    o.holdout_fraction = 0;
    return o;
  }
  const v1::AvatarOptions& ao = request.avatar_options();
  if (ao.min_usable_frames() > 0) o.min_usable_frames = ao.min_usable_frames();
  if (ao.min_yaw_coverage_deg() != 0) o.min_yaw_coverage_deg = ao.min_yaw_coverage_deg();
  if (ao.holdout_fraction() != 0) o.holdout_fraction = ao.holdout_fraction();
  return o;
}

}  // namespace

absl::StatusOr<StageResult> RunAnalyzeStage(const AnalyzeStageOptions& base,
                                            const StageContext& ctx) {
  const AnalyzeStageOptions options = Effective(base, *ctx.request);
  std::map<std::string, std::string> manifests = ctx.InputsWithPrefix("ingest.manifest.");
  if (manifests.empty()) return absl::FailedPreconditionError("analyze: no ingested video");
  if (options.holdout_fraction >= 0.5) {
    return absl::InvalidArgumentError(absl::StrCat("holdout_fraction ", options.holdout_fraction,
                                                   " leaves too little to train on; use < 0.5"));
  }
  const int crop_px = ctx.request->avatar_options().train_resolution() > 0
                          ? ctx.request->avatar_options().train_resolution()
                          : options.default_crop_px;
  face::FaceAnalyzerOptions aopts = options.analyzer;
  aopts.crop_size_px = crop_px;
  RETURN_IF_ERROR(aopts.Validate());
  ASSIGN_OR_RETURN(auto model, face::FaceModel::Load(face::kDefaultShapePredictorPath));
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string& out = ctx.output_prefix();

  std::vector<media::FrameManifest> loaded;
  int total_frames = 0;
  for (const auto& [video, key] : manifests) {
    ASSIGN_OR_RETURN(media::FrameManifest m,
                     media::ReadFrameManifest(ctx.store, key.substr(0, key.rfind('/'))));
    total_frames += static_cast<int>(m.frames.size());
    loaded.push_back(std::move(m));
  }

  // 1. Face analysis of every frame of every video.
  json analysis = {{"template", tmpl.name}, {"frames", json::array()}};
  AnalysedFrameSet set;
  set.crop_px = crop_px;
  set.template_name = tmpl.name;
  std::map<std::string, int> drop_counts;
  int done = 0, vi = 0;
  for (const auto& [video, key] : manifests) {
    face::FaceAnalyzer analyzer(model, tmpl, aopts);
    for (const media::FrameEntry& fe : loaded[vi].frames) {
      RETURN_IF_ERROR(ctx.cancel ? ctx.cancel->Check() : absl::OkStatus());
      ASSIGN_OR_RETURN(cv::Mat image, media::LoadFrame(ctx.store, fe));
      ASSIGN_OR_RETURN(face::FrameAnalysis fa, analyzer.Analyze(image, fe.index));
      const std::string reason =
          fa.dropped == face::DropReason::kNone ? "" : std::string(face::DropReasonName(fa.dropped));
      json j = {{"video", video},         {"frame", fe.index},  {"frame_key", fe.key},
                {"timestamp_s", fe.timestamp_s}, {"dropped", reason}, {"note", fa.note}};
      if (fa.has_landmarks) {
        j["landmarks"] = LandmarksJson(fa.landmarks);
        j["pitch_deg"] = fa.features.pitch_deg;
        j["yaw_deg"] = fa.features.yaw_deg;
        j["lighting"] = std::vector<float>(fa.features.lighting.begin(), fa.features.lighting.end());
        j["sharpness"] = fa.sharpness;
        j["tracked"] = fa.tracked;
      }
      analysis["frames"].push_back(j);
      if (reason.empty() && fa.crop.has_value()) {
        AnalysedFrame f;
        f.video = video;
        f.frame = fe.index;
        f.id = absl::StrCat(video, "/", fe.index);
        f.frame_key = fe.key;
        f.width = image.cols;
        f.height = image.rows;
        f.timestamp_s = fe.timestamp_s;
        f.crop_key = absl::StrFormat("%scrops/%s/%06d.png", out, video, fe.index);
        RETURN_IF_ERROR(PutPng(ctx.store, f.crop_key, fa.crop->image));
        f.image_from_crop = fa.crop->image_from_crop;
        f.landmarks = fa.landmarks;
        f.pitch_deg = fa.features.pitch_deg;
        f.yaw_deg = fa.features.yaw_deg;
        f.roll_deg = fa.features.roll_deg;
        f.lighting.assign(fa.features.lighting.begin(), fa.features.lighting.end());
        f.expression = fa.features.expression;
        f.expression_norm = Norm(f.expression);
        f.sharpness = fa.sharpness;
        set.frames.push_back(std::move(f));
      } else {
        ++drop_counts[reason.empty() ? "no_crop" : reason];
      }
      ++done;
      ctx.Report(0.9 * done / std::max(1, total_frames),
                 absl::StrCat("analysed ", done, " of ", total_frames, " frames, ",
                              set.frames.size(), " usable"));
    }
    ++vi;
  }
  const std::string analysis_key = out + "analysis.json";
  RETURN_IF_ERROR(ctx.store->Put(analysis_key, analysis.dump()).status());

  // 2. Gates: enough usable frames, enough pose coverage.
  const int usable = static_cast<int>(set.frames.size());
  std::string reasons;
  for (const auto& [r, n] : drop_counts) absl::StrAppend(&reasons, reasons.empty() ? "" : ", ", n, " ", r);
  if (usable == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "no usable face in ", total_frames, " frames (", reasons,
        "); record the face well lit, filling a good part of the frame"));
  }
  if (usable < options.min_usable_frames) {
    return absl::FailedPreconditionError(absl::StrCat(
        "only ", usable, " usable frames in ", total_frames, " (", reasons.empty() ? "none dropped" : reasons,
        "); need >= ", options.min_usable_frames,
        ": record longer, with the face well lit and filling a good part of the frame"));
  }
  double max_abs_yaw = 0;
  for (const auto& f : set.frames) max_abs_yaw = std::max(max_abs_yaw, std::abs(f.yaw_deg));
  if (options.min_yaw_coverage_deg > 0 && max_abs_yaw < options.min_yaw_coverage_deg) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "no frames with |yaw| >= %.0f° (largest %.1f°): turn your head slowly left and right "
        "so the sides of the head are seen (or lower min_yaw_coverage_deg to accept a "
        "frontal-only avatar whose sides are extrapolated)",
        options.min_yaw_coverage_deg, max_abs_yaw));
  }

  // 3. Held-out split (time order within each video, every k-th frame).
  if (options.holdout_fraction > 0) {
    const int k = std::max(2, static_cast<int>(std::lround(1.0 / options.holdout_fraction)));
    for (int i = 0; i < usable; ++i) set.frames[i].held_out = (i % k) == k / 2;
  }
  const std::string frames_key = out + "frames.json";
  RETURN_IF_ERROR(WriteAnalysedFrames(ctx.store, frames_key, set));

  // 4. The tree over the training frames.
  curation::TreeInput input;
  input.level_names = {"pose", "lighting", "expression"};
  int training = 0;
  for (const AnalysedFrame& f : set.frames) {
    if (f.held_out) continue;
    face::FaceFeatures ff;
    ff.pitch_deg = f.pitch_deg;
    ff.yaw_deg = f.yaw_deg;
    std::copy_n(f.lighting.begin(), std::min(f.lighting.size(), ff.lighting.size()), ff.lighting.begin());
    ff.expression = f.expression;
    RETURN_IF_ERROR(input.Add(f.id, face::TreeLevels(ff)));
    ++training;
  }
  ASSIGN_OR_RETURN(curation::HierarchicalTree tree,
                   curation::HierarchicalTree::Build(std::move(input), options.tree));
  const std::string tree_key = out + "tree.bin";
  RETURN_IF_ERROR(curation::SaveTree(*ctx.store, tree_key, tree).status());

  StageResult result;
  result.outputs["analysis"] = analysis_key;
  result.outputs["frames"] = frames_key;
  result.outputs["tree"] = tree_key;
  result.AddArtifact("analyze/analysis.json", analysis_key, "application/json");
  result.AddArtifact("analyze/frames.json", frames_key, "application/json");
  ctx.Report(1.0, absl::StrFormat("%d usable of %d frames (%d for training, %d held out), "
                                  "|yaw| up to %.0f°",
                                  usable, total_frames, training, usable - training, max_abs_yaw));
  return result;
}

}  // namespace avatar

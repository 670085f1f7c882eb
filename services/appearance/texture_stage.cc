// The "texture" stage (METHOD.md §5 steps 5–6): loads the trained deepfake, the personalised
// head, the turntable and the curated matches, and runs CaptureTexture.
#include <algorithm>
#include <cmath>
#include <map>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/deepfake/model.h"
#include "common/render/turntable_dataset.h"
#include "common/util/status_macros.h"
#include "services/appearance/appearance_stages.h"
#include "services/appearance/avatar_head.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

// The evenly spaced subset of n indices out of [0, size).
std::vector<size_t> Even(size_t size, size_t n) {
  std::vector<size_t> out;
  if (size == 0) return out;
  n = std::min(n, size);
  for (size_t k = 0; k < n; ++k) out.push_back(k * size / n);
  return out;
}

}  // namespace

absl::StatusOr<TextureCaptureOptions> JobTextureOptions(const AppearanceStageOptions& options,
                                                        const StageContext& ctx) {
  const v1::AvatarOptions& ao = ctx.request->avatar_options();
  TextureCaptureOptions topts = options.texture;
  if (ao.texture_size() > 0) topts.texture_size = ao.texture_size();
  if (ao.texture_views() > 0) topts.face_views = ao.texture_views();
  RETURN_IF_ERROR(topts.Validate());
  return topts;
}

absl::StatusOr<StageResult> RunTextureStage(const AppearanceStageOptions& options,
                                            const StageContext& ctx) {
  ASSIGN_OR_RETURN(TextureCaptureOptions topts, JobTextureOptions(options, ctx));
  ASSIGN_OR_RETURN(std::string model_key, ctx.Input("train.model"));
  ASSIGN_OR_RETURN(std::string turntable_prefix, ctx.Input("turntable.dataset"));
  ASSIGN_OR_RETURN(std::string curated_key, ctx.Input("curate.dataset"));
  ASSIGN_OR_RETURN(head::HeadMesh mesh, LoadJobHead(ctx));
  ASSIGN_OR_RETURN(auto model, deepfake::DeepfakeModel::Load(*ctx.store, model_key));
  ASSIGN_OR_RETURN(render::TurntableDataset tt, render::ReadTurntableManifest(ctx.store, turntable_prefix));
  ASSIGN_OR_RETURN(nlohmann::json curated, GetJson(ctx.store, curated_key));

  // Best real match (lowest rank) of every render.
  std::map<int, nlohmann::json> best;  // render index -> item
  for (const auto& item : curated.at("items")) {
    const int r = item.value("render", -1);
    auto it = best.find(r);
    if (it == best.end() || item.value("rank", 0) < it->second.value("rank", 0)) best[r] = item;
  }
  if (best.empty()) return absl::FailedPreconditionError("texture: the curated set is empty");

  // Face views: renders within the yaw limit that have a match, evenly spaced.
  std::vector<const render::TurntableSampleInfo*> eligible;
  for (const auto& s : tt.samples) {
    if (std::abs(s.view.yaw_deg) <= topts.face_view_max_abs_yaw_deg && best.count(s.index)) {
      eligible.push_back(&s);
    }
  }
  if (eligible.empty()) return absl::FailedPreconditionError("texture: no matched render within the yaw limit");
  std::vector<RenderView> renders;
  for (size_t i : Even(eligible.size(), topts.face_views)) {
    const render::TurntableSampleInfo& s = *eligible[i];
    RenderView v;
    v.index = s.index;
    v.yaw_deg = s.view.yaw_deg;
    v.pitch_deg = s.view.pitch_deg;
    ASSIGN_OR_RETURN(v.color, GetImage(ctx.store, s.color_key));
    v.camera = s.camera;
    if (s.landmarks.size() != 68) return absl::DataLossError("turntable sample without 68 landmarks");
    for (int k = 0; k < 68; ++k) v.landmarks[k] = s.landmarks[k].pixel.cast<double>();
    renders.push_back(std::move(v));
  }

  // Real frames: distinct best matches over all renders (head pass), evenly up to head_views,
  // plus the face views' own matches (preview).
  std::vector<std::string> distinct;
  std::map<std::string, const nlohmann::json*> by_id;
  for (const auto& [r, item] : best) {
    const std::string id = item.at("id").get<std::string>();
    if (by_id.emplace(id, &item).second) distinct.push_back(id);
  }
  std::vector<std::string> wanted;
  for (size_t i : Even(distinct.size(), topts.head_views)) wanted.push_back(distinct[i]);
  for (const RenderView& v : renders) {
    const std::string id = best.at(v.index).at("id").get<std::string>();
    if (std::find(wanted.begin(), wanted.end(), id) == wanted.end()) wanted.push_back(id);
  }
  topts.head_views = static_cast<int>(wanted.size());
  std::vector<RealView> reals;
  std::map<std::string, int> real_index;
  for (const std::string& id : wanted) {
    const nlohmann::json& item = *by_id.at(id);
    RealView v;
    v.id = id;
    ASSIGN_OR_RETURN(v.image, GetImage(ctx.store, item.at("frame_key").get<std::string>()));
    const auto& lm = item.at("landmarks");
    for (int k = 0; k < 68; ++k) v.landmarks[k] = {lm[k][0].get<double>(), lm[k][1].get<double>()};
    real_index[id] = static_cast<int>(reals.size());
    reals.push_back(std::move(v));
  }
  std::vector<int> render_match;
  for (const RenderView& v : renders) render_match.push_back(real_index.at(best.at(v.index).at("id").get<std::string>()));

  auto progress = [&](double f, const std::string& m) { ctx.Report(f, m); };
  ASSIGN_OR_RETURN(CapturedTexture captured,
                   CaptureTexture(mesh, *model, renders, reals, render_match, topts, ctx.cancel, progress));

  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string& out = ctx.output_prefix();
  const std::string texture_key = out + "texture.png";
  const std::string baseline_key = out + "baseline_texture.png";
  const std::string pairs_key = out + "renders_vs_matches.png";
  const std::string report_key = out + "report.json";
  RETURN_IF_ERROR(PutPng(ctx.store, texture_key, captured.texture));
  RETURN_IF_ERROR(PutPng(ctx.store, baseline_key, captured.baseline));
  RETURN_IF_ERROR(PutPng(ctx.store, pairs_key, captured.side_by_side));
  RETURN_IF_ERROR(PutJson(ctx.store, report_key,
                          {{"texture_size", topts.texture_size},
                           {"face_views", renders.size()},
                           {"head_views", reals.size()},
                           {"face_photons", captured.face_photons},
                           {"head_photons", captured.head_photons},
                           {"face_chart_coverage", captured.face_coverage},
                           {"head_coverage", captured.head_coverage},
                           {"head_pose_fit_rms_iod", captured.head_fit_rms_iod}}));
  StageResult result;
  result.outputs["texture"] = texture_key;
  result.outputs["baseline"] = baseline_key;
  result.AddArtifact("texture/texture.png", texture_key, "image/png");
  result.AddArtifact("texture/baseline_texture.png", baseline_key, "image/png");
  result.AddArtifact("texture/renders_vs_matches.png", pairs_key, "image/png");
  result.AddArtifact("texture/report.json", report_key, "application/json");
  return result;
}

}  // namespace avatar

// The "export" stage: the textured, rigged GLB (the job's avatar.glb), a turntable strip of
// the textured avatar, and the held-out evaluation against the baseline texture.
#include <optional>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/gltf/gltf_export.h"
#include "common/rig/rig.h"
#include "common/texture/texture_image.h"
#include "common/util/status_macros.h"
#include "services/appearance/appearance_stages.h"
#include "services/appearance/avatar_head.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

gltf::RgbImage ToRgbImage(const cv::Mat& bgr8) {
  cv::Mat rgb;
  cv::cvtColor(bgr8, rgb, cv::COLOR_BGR2RGB);
  gltf::RgbImage img;
  img.width = rgb.cols;
  img.height = rgb.rows;
  img.rgb.assign(rgb.data, rgb.data + rgb.total() * 3);  // continuous: cvtColor allocated it
  return img;
}

// Views of the textured head over yaw, side by side (8-bit BGR).
absl::StatusOr<cv::Mat> TurntableStrip(const head::HeadMesh& head, const render::Texture& texture,
                                       int cell_px, int views) {
  ASSIGN_OR_RETURN(render::TurntableScene scene, render::HeadTurntableScene(head, &head.positions, &texture));
  render::TurntableOptions tt;
  tt.resolution = cell_px;
  render::RenderOptions ro;
  ro.ambient = 0.8f;
  ro.diffuse = 0.3f;
  ro.background = Eigen::Vector3f(0.25f, 0.25f, 0.25f);
  ro.output_segmentation = false;
  ro.output_uv = false;
  ro.output_depth = false;
  ro.output_normals = false;
  ro.output_triangle_ids = false;
  cv::Mat strip(cell_px, cell_px * views, CV_8UC3);
  render::Renderer renderer;
  render::RenderOutputs out;
  for (int i = 0; i < views; ++i) {
    render::TurntableView view;
    view.yaw_deg = views == 1 ? 0.0 : -80.0 + 160.0 * i / (views - 1);
    const render::Camera cam = render::TurntableCamera(scene, tt, view);
    RETURN_IF_ERROR(renderer.Render(scene.mesh, cam, &texture, nullptr, ro, {}, &out));
    texture::Bgr8FromRgb(out.color).copyTo(strip(cv::Rect(i * cell_px, 0, cell_px, cell_px)));
  }
  return strip;
}

}  // namespace

absl::StatusOr<std::vector<RealView>> LoadHeldOutViews(const StageContext& ctx, int max_frames) {
  ASSIGN_OR_RETURN(std::string frames_key, ctx.Input("analyze.frames"));
  ASSIGN_OR_RETURN(AnalysedFrameSet set, ReadAnalysedFrames(ctx.store, frames_key));
  std::vector<RealView> held_out;
  for (const AnalysedFrame* f : set.HeldOut()) {
    if (static_cast<int>(held_out.size()) >= max_frames) break;
    RealView v;
    v.id = f->id;
    ASSIGN_OR_RETURN(v.image, GetImage(ctx.store, f->frame_key));
    v.landmarks = f->landmarks;
    held_out.push_back(std::move(v));
  }
  return held_out;
}

absl::StatusOr<StageResult> RunExportStage(const AppearanceStageOptions& options,
                                           const StageContext& ctx) {
  ASSIGN_OR_RETURN(std::string texture_key, ctx.Input("texture.texture"));
  ASSIGN_OR_RETURN(std::string baseline_key, ctx.Input("texture.baseline"));
  ASSIGN_OR_RETURN(head::HeadMesh head, LoadJobHead(ctx));
  ASSIGN_OR_RETURN(cv::Mat texture_bgr, GetImage(ctx.store, texture_key));
  ASSIGN_OR_RETURN(cv::Mat baseline_bgr, GetImage(ctx.store, baseline_key));
  ASSIGN_OR_RETURN(rig::Rig rig, rig::BuildArkitRig(head));
  const gltf::RgbImage rgb = ToRgbImage(texture_bgr);
  ASSIGN_OR_RETURN(std::string glb, gltf::ExportAvatarGlb(head, rig, &rgb, {}));
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string& out = ctx.output_prefix();
  StageResult result;
  const std::string glb_key = out + "avatar.glb";
  RETURN_IF_ERROR(ctx.store->Put(glb_key, glb).status());
  result.outputs["avatar"] = glb_key;
  result.AddArtifact("avatar.glb", glb_key, "model/gltf-binary");
  ctx.Report(0.2, absl::StrFormat("avatar.glb: %.1f MB", glb.size() / 1e6));

  ASSIGN_OR_RETURN(render::Texture ours, texture::TextureFromBgr8(texture_bgr));
  ASSIGN_OR_RETURN(render::Texture baseline, texture::TextureFromBgr8(baseline_bgr));
  ASSIGN_OR_RETURN(cv::Mat strip, TurntableStrip(head, ours, options.preview_px, options.preview_views));
  const std::string strip_key = out + "turntable.png";
  RETURN_IF_ERROR(PutPng(ctx.store, strip_key, strip));
  result.AddArtifact("export/turntable.png", strip_key, "image/png");
  ctx.Report(0.4, "turntable preview written");

  // Held-out evaluation: ours vs the baseline texture on the same geometry and poses.
  ASSIGN_OR_RETURN(std::vector<RealView> held_out, LoadHeldOutViews(ctx, options.evaluation.max_frames));
  nlohmann::json evaluation;
  if (held_out.empty()) {
    evaluation = {{"skipped", "no held-out frames (holdout_fraction < 0)"}};
  } else {
    std::optional<render::Texture> reference;
    if (options.evaluation.in_sample_reference) {
      ctx.Report(0.5, absl::StrFormat("in-sample reference from %d held-out frames", held_out.size()));
      // Splatted exactly as the texture stage splatted the baseline (the job's texture size).
      ASSIGN_OR_RETURN(TextureCaptureOptions splatting, JobTextureOptions(options, ctx));
      ASSIGN_OR_RETURN(reference, BuildReferenceTexture(head, held_out, options.evaluation,
                                                        splatting, ctx.cancel));
    }
    ctx.Report(0.6, absl::StrFormat("scoring %d held-out frames", held_out.size()));
    ASSIGN_OR_RETURN(EvaluationResult ev,
                     EvaluateTextures(head, ours, baseline, held_out, options.evaluation, ctx.cancel,
                                      reference ? &*reference : nullptr));
    evaluation = ev.ToJson();
    const std::string ev_png = out + "evaluation.png";
    RETURN_IF_ERROR(PutPng(ctx.store, ev_png, ev.preview));
    result.AddArtifact("export/evaluation.png", ev_png, "image/png");
    ctx.Report(0.95, absl::StrFormat("held-out PSNR %.2f dB (baseline %.2f dB%s), SSIM %.3f (%.3f)",
                                     ev.mean_psnr_ours, ev.mean_psnr_baseline,
                                     ev.has_reference ? absl::StrFormat("; in-sample reference %.2f dB",
                                                                        ev.mean_psnr_reference)
                                                      : "",
                                     ev.mean_ssim_ours, ev.mean_ssim_baseline));
  }
  const std::string ev_key = out + "evaluation.json";
  RETURN_IF_ERROR(PutJson(ctx.store, ev_key, evaluation));
  result.outputs["evaluation"] = ev_key;
  result.AddArtifact("export/evaluation.json", ev_key, "application/json");
  return result;
}

}  // namespace avatar

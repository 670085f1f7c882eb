#include "services/appearance/evaluation.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "common/texture/image_metrics.h"
#include "common/texture/texture_image.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

// The evenly spaced subset of held_out that is scored.
std::vector<const RealView*> ScoredFrames(const std::vector<RealView>& held_out, int max_frames) {
  const size_t n = std::min<size_t>(held_out.size(), std::max(0, max_frames));
  std::vector<const RealView*> frames;
  for (size_t k = 0; k < n; ++k) frames.push_back(&held_out[k * held_out.size() / n]);
  return frames;
}

}  // namespace

nlohmann::json EvaluationResult::ToJson() const {
  nlohmann::json frames_json = nlohmann::json::array();
  for (const FrameScore& f : frames) {
    frames_json.push_back({{"id", f.id},
                           {"fit_rms_iod", f.fit_rms_iod},
                           {"mask_px", f.mask_px},
                           {"psnr_ours_db", f.psnr_ours},
                           {"psnr_baseline_db", f.psnr_baseline},
                           {"ssim_ours", f.ssim_ours},
                           {"ssim_baseline", f.ssim_baseline}});
    if (has_reference) {
      frames_json.back()["psnr_reference_db"] = f.psnr_reference;
      frames_json.back()["ssim_reference"] = f.ssim_reference;
    }
  }
  nlohmann::json j = {{"metric", "PSNR/SSIM inside the face-skin mask, held-out frames, 8-bit BGR"},
          {"held_out_frames", frames.size()},
          {"mean_psnr_ours_db", mean_psnr_ours},
          {"mean_psnr_baseline_db", mean_psnr_baseline},
          {"psnr_gain_db", mean_psnr_ours - mean_psnr_baseline},
          {"mean_ssim_ours", mean_ssim_ours},
          {"mean_ssim_baseline", mean_ssim_baseline},
          {"frames", frames_json}};
  if (has_reference) {
    j["in_sample_reference"] = {
        {"what", "the scored frames' own pixels splatted through their fitted poses like the "
                 "baseline's, scored on those same frames: what the splatting makes of perfect "
                 "data, about what a deepfake whose output were the frame itself would give"},
        {"mean_psnr_db", mean_psnr_reference},
        {"mean_ssim", mean_ssim_reference},
        {"headroom_over_baseline_db", mean_psnr_reference - mean_psnr_baseline}};
  }
  return j;
}

absl::Status RenderTextured(render::Renderer& renderer, const HeadGeometry& head,
                            const render::Texture& texture, const render::Camera& camera,
                            int supersampling, cv::Mat* bgr, cv::Mat* face_mask) {
  render::RenderOptions ro;
  ro.supersampling = supersampling;
  ro.ambient = 1.0f;
  ro.diffuse = 0.0f;
  ro.output_segmentation = false;
  ro.output_uv = false;
  ro.output_depth = false;
  ro.output_normals = false;
  render::RenderOutputs out;
  RETURN_IF_ERROR(renderer.Render(head.mesh, camera, &texture, nullptr, ro, {}, &out));
  const int w = camera.width, h = camera.height;
  *bgr = texture::Bgr8FromRgb(out.color);
  *face_mask = cv::Mat::zeros(h, w, CV_8U);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const int32_t t = *out.triangle_id.at(x, y);
      if (t >= 0 && *out.coverage.at(x, y) >= 0.999f && head.part[t] == head::Part::kFace) {
        face_mask->at<uint8_t>(y, x) = 255;
      }
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<EvaluationResult> EvaluateTextures(const head::HeadMesh& mesh,
                                                  const render::Texture& ours,
                                                  const render::Texture& baseline,
                                                  const std::vector<RealView>& held_out,
                                                  const EvaluationOptions& options,
                                                  const CancelToken* cancel,
                                                  const render::Texture* reference) {
  if (held_out.empty()) {
    return absl::FailedPreconditionError("evaluation needs held-out frames (holdout_fraction > 0)");
  }
  ASSIGN_OR_RETURN(fit::RigidFitContext fit_ctx, fit::RigidFitContext::Create(mesh));
  ASSIGN_OR_RETURN(HeadGeometry geometry, PrepareHeadGeometry(mesh));
  render::Renderer renderer;
  EvaluationResult result;
  const std::vector<const RealView*> scored = ScoredFrames(held_out, options.max_frames);
  const int n = static_cast<int>(scored.size());
  result.has_reference = reference != nullptr;
  constexpr int kPreviewRows = 4;
  constexpr int kCell = 160;
  result.preview = cv::Mat(std::min(n, kPreviewRows) * kCell, 3 * kCell, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int k = 0; k < n; ++k) {
    RETURN_IF_ERROR(cancel ? cancel->Check() : absl::OkStatus());
    const RealView& v = *scored[k];
    ASSIGN_OR_RETURN(fit::RigidFit pose, fit::FitRigidPose(fit_ctx, mesh, mesh.positions, v.landmarks,
                                                           v.image.cols, v.image.rows, options.pose_fit));
    cv::Mat img_ours, img_base, mask, unused;
    RETURN_IF_ERROR(RenderTextured(renderer, geometry, ours, pose.camera, options.supersampling, &img_ours, &mask));
    RETURN_IF_ERROR(RenderTextured(renderer, geometry, baseline, pose.camera, options.supersampling, &img_base, &unused));
    if (options.mask_erode_px > 0) {
      cv::erode(mask, mask, cv::getStructuringElement(cv::MORPH_RECT,
                                                      cv::Size(2 * options.mask_erode_px + 1,
                                                               2 * options.mask_erode_px + 1)));
    }
    FrameScore s;
    s.id = v.id;
    s.fit_rms_iod = pose.rms_iod;
    s.mask_px = cv::countNonZero(mask);
    if (s.mask_px < 50) continue;  // face too small or off-frame: no meaningful score
    ASSIGN_OR_RETURN(s.psnr_ours, texture::MaskedPsnr(img_ours, v.image, mask));
    ASSIGN_OR_RETURN(s.psnr_baseline, texture::MaskedPsnr(img_base, v.image, mask));
    ASSIGN_OR_RETURN(s.ssim_ours, texture::MaskedSsim(img_ours, v.image, mask));
    ASSIGN_OR_RETURN(s.ssim_baseline, texture::MaskedSsim(img_base, v.image, mask));
    if (reference != nullptr) {
      cv::Mat img_ref;
      RETURN_IF_ERROR(RenderTextured(renderer, geometry, *reference, pose.camera, options.supersampling, &img_ref, &unused));
      ASSIGN_OR_RETURN(s.psnr_reference, texture::MaskedPsnr(img_ref, v.image, mask));
      ASSIGN_OR_RETURN(s.ssim_reference, texture::MaskedSsim(img_ref, v.image, mask));
    }
    if (static_cast<int>(result.frames.size()) < kPreviewRows) {
      // Crop around the face mask for the preview row.
      cv::Rect box = cv::boundingRect(mask);
      const int side = std::max(box.width, box.height) * 13 / 10;
      cv::Rect sq(box.x + box.width / 2 - side / 2, box.y + box.height / 2 - side / 2, side, side);
      sq &= cv::Rect(0, 0, v.image.cols, v.image.rows);
      const int row = static_cast<int>(result.frames.size());
      const cv::Mat* srcs[3] = {&v.image, &img_ours, &img_base};
      for (int c = 0; c < 3; ++c) {
        cv::Mat tile;
        cv::resize((*srcs[c])(sq), tile, cv::Size(kCell, kCell), 0, 0, cv::INTER_AREA);
        tile.copyTo(result.preview(cv::Rect(c * kCell, row * kCell, kCell, kCell)));
      }
    }
    result.frames.push_back(s);
  }
  if (result.frames.empty()) {
    return absl::FailedPreconditionError("evaluation: no held-out frame shows enough face");
  }
  for (const FrameScore& s : result.frames) {
    result.mean_psnr_ours += s.psnr_ours / result.frames.size();
    result.mean_psnr_baseline += s.psnr_baseline / result.frames.size();
    result.mean_ssim_ours += s.ssim_ours / result.frames.size();
    result.mean_ssim_baseline += s.ssim_baseline / result.frames.size();
    result.mean_psnr_reference += s.psnr_reference / result.frames.size();
    result.mean_ssim_reference += s.ssim_reference / result.frames.size();
  }
  return result;
}

absl::StatusOr<render::Texture> BuildReferenceTexture(const head::HeadMesh& mesh,
                                                      const std::vector<RealView>& held_out,
                                                      const EvaluationOptions& options,
                                                      const TextureCaptureOptions& splatting,
                                                      const CancelToken* cancel) {
  std::vector<RealView> frames;
  for (const RealView* v : ScoredFrames(held_out, options.max_frames)) frames.push_back(*v);
  if (frames.empty()) {
    return absl::FailedPreconditionError("evaluation needs held-out frames (holdout_fraction > 0)");
  }
  ASSIGN_OR_RETURN(RealSplat splat, SplatRealViews(mesh, frames, splatting, cancel));
  ASSIGN_OR_RETURN(cv::Mat bgr, FilledBgr8(splat.estimate));
  return texture::TextureFromBgr8(bgr);
}

}  // namespace avatar

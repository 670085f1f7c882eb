// Evaluation of a captured avatar texture against held-out video frames (issue #6): the
// avatar's pose is fitted to each held-out frame's landmarks, the textured head is rendered
// unlit into the frame, and PSNR / SSIM are measured inside the face-skin mask. Two textures
// are compared on identical geometry and poses: ours (deepfake face + real head) and the
// baseline (real pixels only). No RPC code.
#ifndef AVATAR_SERVICES_APPEARANCE_EVALUATION_H_
#define AVATAR_SERVICES_APPEARANCE_EVALUATION_H_

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"
#include "common/fit/rigid_fit.h"
#include "common/head/head_mesh.h"
#include "common/render/render_mesh.h"
#include "common/util/cancel.h"
#include "services/appearance/texture_capture.h"

namespace avatar {

struct EvaluationOptions {
  fit::RigidFitOptions pose_fit;
  int mask_erode_px = 2;  // drop silhouette pixels of the face mask
  int max_frames = 60;    // evenly spaced subset of the held-out frames
  int supersampling = 2;
  // Also score BuildReferenceTexture's in-sample reference (splats the scored frames: about
  // 0.5 s per 720p frame on 2 cores: ~30 s for 60 frames).
  bool in_sample_reference = true;
};

struct FrameScore {
  std::string id;
  double fit_rms_iod = 0;
  int mask_px = 0;
  double psnr_ours = 0, psnr_baseline = 0;  // dB, 8-bit BGR
  double ssim_ours = 0, ssim_baseline = 0;
  double psnr_reference = 0, ssim_reference = 0;  // 0 without a reference texture
};

struct EvaluationResult {
  std::vector<FrameScore> frames;
  double mean_psnr_ours = 0, mean_psnr_baseline = 0;
  double mean_ssim_ours = 0, mean_ssim_baseline = 0;
  bool has_reference = false;
  double mean_psnr_reference = 0, mean_ssim_reference = 0;
  cv::Mat preview;  // a few rows of frame | ours | baseline
  nlohmann::json ToJson() const;
};

// The head rendered with `texture` (unlit: the texture already holds the lit appearance) into
// `camera`: 8-bit BGR, and the face-skin mask (CV_8U) of fully covered pixels.
absl::Status RenderTextured(render::Renderer& renderer, const HeadGeometry& head,
                            const render::Texture& texture, const render::Camera& camera,
                            int supersampling, cv::Mat* bgr, cv::Mat* face_mask);

// FAILED_PRECONDITION when there is no held-out frame. `reference` (optional) is scored on
// the same frames: the in-sample reference of BuildReferenceTexture.
absl::StatusOr<EvaluationResult> EvaluateTextures(const head::HeadMesh& mesh,
                                                  const render::Texture& ours,
                                                  const render::Texture& baseline,
                                                  const std::vector<RealView>& held_out,
                                                  const EvaluationOptions& options,
                                                  const CancelToken* cancel = nullptr,
                                                  const render::Texture* reference = nullptr);

// The in-sample reference: the held-out frames' own pixels splatted through their fitted
// poses, exactly as the baseline splats its training frames. Scored on those same frames it
// is what the splatting makes of perfect data (the frames themselves); its margin over the
// baseline is about what a deepfake whose output were the held-out frame could gain.
absl::StatusOr<render::Texture> BuildReferenceTexture(const head::HeadMesh& mesh,
                                                      const std::vector<RealView>& held_out,
                                                      const EvaluationOptions& options,
                                                      const TextureCaptureOptions& splatting,
                                                      const CancelToken* cancel = nullptr);

}  // namespace avatar

#endif  // AVATAR_SERVICES_APPEARANCE_EVALUATION_H_

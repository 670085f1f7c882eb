// Appearance capture's texture (METHOD.md §5 steps 5–6), free of RPC code:
//  * face texture: for turntable renders I, D(I) = D_R(E(I)) (the deepfake turns the render
//    of the personalised head into the subject) splatted through U(I), face chart only;
//  * head texture: each render's best real match, the head's pose fitted to its landmarks,
//    the real pixels splatted through the fitted U(I) (every chart);
//  * merged by confidence (the face texture takes priority on the face) and pull-push filled.
// The head texture alone is the baseline of the evaluation (no deepfake, paper Fig. 13 top).
#ifndef AVATAR_SERVICES_APPEARANCE_TEXTURE_CAPTURE_H_
#define AVATAR_SERVICES_APPEARANCE_TEXTURE_CAPTURE_H_

#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/deepfake/model.h"
#include "common/fit/rigid_fit.h"
#include "common/head/head_mesh.h"
#include "common/render/camera.h"
#include "common/render/renderer.h"
#include "common/texture/gather.h"
#include "common/util/cancel.h"

namespace avatar {

struct TextureCaptureOptions {
  int texture_size = 1024;
  int face_views = 20;                    // renders whose deepfake feeds the face texture
  double face_view_max_abs_yaw_deg = 60;  // beyond this the swap is unreliable
  int head_views = 40;                    // distinct real frames splatted for the head
  texture::GatherOptions gather;          // size comes from texture_size
  int face_erode_px = 2;                  // silhouette pixels dropped (crop pixels)
  int head_erode_px = 2;                  // (frame pixels)
  // Pixels seeing the surface more obliquely than this (cos of the view angle) make no
  // photon: at grazing angles a pixel spans a long strip of texture and mixes in hair and
  // background. Weights above it grow with the cosine.
  float min_view_cos = 0.35f;
  // Head-texture confidence on the face chart is multiplied by this before the merge. 1 is
  // METHOD.md's plain merge by confidence (1/radius), where dense real pixels dominate and
  // the deepfake fills what they miss; < 1 gives the deepfake priority on the face. On the
  // 30 s sample at 64² training, 1.0 scores 25.7 dB held-out PSNR and 0.2 scores 23.7 dB
  // (docs/PERFORMANCE.md, appearance_eval).
  float head_confidence_on_face = 1.0f;
  fit::RigidFitOptions pose_fit;
  absl::Status Validate() const;
};

// One turntable render (colour as stored, its camera and 68 projected landmarks).
struct RenderView {
  int index = 0;
  double yaw_deg = 0, pitch_deg = 0;
  cv::Mat color;  // 8-bit BGR
  render::Camera camera;
  std::array<Eigen::Vector2d, 68> landmarks;
};

// One real frame with its landmarks.
struct RealView {
  std::string id;
  cv::Mat image;  // 8-bit BGR, full frame
  std::array<Eigen::Vector2d, 68> landmarks;
};

// Per-pixel geometry of a view of the head: UV, chart, valid mask and cos of the view angle.
struct ViewGeometry {
  cv::Mat uv;      // CV_32FC2, glTF UV
  cv::Mat valid;   // CV_8U, 1 where a triangle is seen
  cv::Mat chart;   // CV_8U, texture::kNoChart outside
  cv::Mat weight;  // CV_32F, max(0, cos(view angle))
  cv::Mat part;    // CV_8U, head::Part of the triangle, 255 outside
};

// The head prepared once for the many renders of a capture or an evaluation.
struct HeadGeometry {
  render::RenderMesh mesh;          // positions (head frame), uvs, triangles
  std::vector<uint8_t> chart;       // texture chart per triangle (texture/charts.h)
  std::vector<head::Part> part;     // part per triangle
};
absl::StatusOr<HeadGeometry> PrepareHeadGeometry(const head::HeadMesh& mesh);

// Renders the geometry outputs of the head through camera.
absl::StatusOr<ViewGeometry> RenderViewGeometry(render::Renderer& renderer,
                                                const HeadGeometry& head,
                                                const render::Camera& camera);

struct CapturedTexture {
  texture::TextureEstimate face;      // from the deepfake (face chart)
  texture::TextureEstimate head;      // from real matches (all charts) = the baseline's data
  cv::Mat texture;                    // CV_8UC3 BGR, merged + filled: the avatar's texture
  cv::Mat baseline;                   // CV_8UC3 BGR, head estimate alone, filled
  cv::Mat side_by_side;               // preview: render | D(render) | best real match
  int face_photons = 0, head_photons = 0;
  double face_coverage = 0;           // fraction of face-chart texels with face data
  double head_coverage = 0;           // fraction of charted texels with head data
  double head_fit_rms_iod = 0;        // mean landmark error of the pose fits
};

// Real frames splatted through the head posed by a rigid fit to each frame's landmarks, on
// every chart: the head texture's data (alone, the baseline's). on_view(done, total) after
// each frame.
struct RealSplat {
  texture::TextureEstimate estimate;
  int photons = 0;
  double fit_rms_iod = 0;  // mean landmark error of the pose fits
};
absl::StatusOr<RealSplat> SplatRealViews(const head::HeadMesh& mesh,
                                         const std::vector<RealView>& views,
                                         const TextureCaptureOptions& options,
                                         const CancelToken* cancel = nullptr,
                                         const std::function<void(int, int)>& on_view = {});

// The estimate with its unseen texels pull-push filled, as 8-bit BGR.
absl::StatusOr<cv::Mat> FilledBgr8(const texture::TextureEstimate& estimate);

// renders: the face views (caller picks them); reals: distinct real frames (the renders'
// best matches) for the head pass, up to head_views of them evenly spaced;
// render_match[i]: index into reals of renders[i]'s best match (-1: none), for the preview.
absl::StatusOr<CapturedTexture> CaptureTexture(const head::HeadMesh& mesh,
                                               const deepfake::DeepfakeModel& model,
                                               const std::vector<RenderView>& renders,
                                               const std::vector<RealView>& reals,
                                               const std::vector<int>& render_match,
                                               const TextureCaptureOptions& options,
                                               const CancelToken* cancel = nullptr,
                                               const ProgressFn& progress = {});

}  // namespace avatar

#endif  // AVATAR_SERVICES_APPEARANCE_TEXTURE_CAPTURE_H_

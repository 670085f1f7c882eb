// The random synthetic set of METHOD.md §7: rig parameter vectors sampled with per-region
// sparsity and a truncated-Gaussian head pose, each rendered with T_seg (region colours) into
// a segmentation image, a label image and the 68 projected landmarks. Storage in an
// ObjectStore is in segset_dataset.h.
#ifndef AVATAR_COMMON_MOTION_RANDOM_RIG_SET_H_
#define AVATAR_COMMON_MOTION_RANDOM_RIG_SET_H_

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"
#include "common/render/camera.h"
#include "common/render/image.h"
#include "common/render/renderer.h"
#include "common/rig/rig.h"
#include "common/util/cancel.h"

namespace avatar::motion {

// Sparsity groups, from the ARKit names (ShapeGroupOf): eyeXxxLeft (7) / eyeXxxRight (7),
// brow* (5), jaw* (4), mouth* (23: the lips), cheek* + noseSneer* (5), tongueOut (1).
enum class ShapeGroup : int { kEyeLeft = 0, kEyeRight, kBrows, kJaw, kMouth, kCheekNose, kTongue };
inline constexpr int kNumShapeGroups = 7;
ShapeGroup ShapeGroupOf(int shape);
const char* ShapeGroupName(ShapeGroup group);

struct RandomRigSetOptions {
  int count = 4000;      // samples (METHOD.md §7: e.g. 4,000)
  uint64_t seed = 1;     // same seed, same samples (std::mt19937_64, libstdc++ distributions)
  // Head pose: zero-mean Gaussians truncated to [-max, max] (rejection sampling); a sigma of
  // 0 fixes the angle at 0. Rig convention (rig::HeadPoseFromEuler): pitch > 0 nose down,
  // yaw > 0 nose toward the subject's left (+X), roll about +Z.
  double pitch_sigma_deg = 5;
  double pitch_max_deg = 10;
  double yaw_sigma_deg = 40;
  double yaw_max_deg = 80;
  double roll_sigma_deg = 3;
  double roll_max_deg = 8;
  // Most shapes active per group: a sample draws k uniform in 0..max for each group, picks k
  // distinct shapes of the group uniformly and gives each a weight uniform in [0, 1]; the
  // other shapes are 0. Indexed by ShapeGroup.
  std::array<int, kNumShapeGroups> max_active = {2, 2, 2, 1, 5, 2, 1};
  // Rendering: square images; framing like render/turntable.h (the neutral head's bounding
  // sphere spans `fill` of the width, camera on the head's +Z axis). fill < turntable's 0.9
  // leaves room for the roll and the jaw.
  int resolution = 128;
  double fov_x_deg = 18;
  double fill = 0.8;
  render::RenderOptions render;  // supersampling etc.; the needed outputs are forced on
  absl::Status Validate() const;
};

struct RigSample {
  int index = 0;
  double pitch_deg = 0, yaw_deg = 0, roll_deg = 0;
  Eigen::VectorXf weights;  // 52, ARKit order
};

// The count parameter vectors of options (deterministic in the seed).
absl::StatusOr<std::vector<RigSample>> SampleRigParameters(const RandomRigSetOptions& options);

struct SegSample {
  RigSample params;
  render::Camera camera;        // cam_from_world = cam_from_head (posed head frame)
  render::ImageF segmentation;  // 3 channels, T_seg colours, antialiased
  render::ImageU8 labels;       // head::Region per pixel, render::kBackgroundLabel outside
  std::vector<Eigen::Vector3f> landmarks_head;     // 68 points of S(w), unposed head frame
  std::vector<render::ProjectedLandmark> landmarks;  // their projections and visibility
};

// Renders the template (or any same-topology head) posed by its rig at a fixed camera:
// x_cam = cam_from_world * world_from_head(pitch, yaw, roll) * S(w). Holds the renderer's
// buffers; not thread-safe.
class PosedHeadRenderer {
 public:
  // head and rig must outlive the renderer.
  static absl::StatusOr<std::unique_ptr<PosedHeadRenderer>> Create(
      const head::HeadMesh& head, const rig::Rig& rig, int resolution, double fov_x_deg,
      double fill);
  ~PosedHeadRenderer();

  // Fills out->camera, segmentation, labels, landmarks; colour too when `color` is not null.
  absl::Status Render(const RigSample& params, const render::RenderOptions& options,
                      SegSample* out, render::ImageF* color = nullptr);
  const render::Camera& rest_camera() const { return rest_camera_; }

 private:
  PosedHeadRenderer(const head::HeadMesh& head, const rig::Rig& rig);
  const head::HeadMesh& head_;
  const rig::Rig& rig_;
  render::Camera rest_camera_;  // cam_from_world for the unposed head
  std::unique_ptr<render::Renderer> renderer_;
  Eigen::Matrix3Xf positions_;
};

// Samples and renders the set, handing each sample to sink in order. Progress per sample;
// CANCELLED between samples.
absl::Status RenderRandomRigSet(const head::HeadMesh& head, const rig::Rig& rig,
                                const RandomRigSetOptions& options,
                                const std::function<absl::Status(SegSample&&)>& sink,
                                const CancelToken* cancel = nullptr,
                                const ProgressFn& progress = {});

}  // namespace avatar::motion

#endif  // AVATAR_COMMON_MOTION_RANDOM_RIG_SET_H_

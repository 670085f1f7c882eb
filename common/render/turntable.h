// Turntable (METHOD.md §5 step 2): N renders of the head over a pitch x yaw grid, each with
// its exact pose, colour, UV image U(I), segmentation image T_seg and the 68 landmarks with
// visibility. This is the synthetic dataset type that curation and training consume; see
// turntable_dataset.h for how it is stored.
#ifndef AVATAR_COMMON_RENDER_TURNTABLE_H_
#define AVATAR_COMMON_RENDER_TURNTABLE_H_

#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"
#include "common/render/camera.h"
#include "common/render/image.h"
#include "common/render/render_mesh.h"
#include "common/render/renderer.h"
#include "common/util/cancel.h"

namespace avatar::render {

struct TurntableOptions {
  int count = 200;               // number of renders
  double pitch_min_deg = -20;    // > 0 tilts the face up (chin up)
  double pitch_max_deg = 20;
  double yaw_min_deg = -80;      // > 0 turns the face toward the subject's left (image right)
  double yaw_max_deg = 80;
  int resolution = 128;          // square images, pixels
  double fov_x_deg = 18;         // a portrait lens; the head is framed by `fill`
  double fill = 0.9;             // the head's bounding sphere spans this fraction of the width
  // Supersampling, light, background. The outputs a turntable needs are forced on.
  RenderOptions render;
  absl::Status Validate() const;
};

// One view of the grid. The head rotates in front of a fixed camera on its +Z axis:
//   x_in_cam = F * Rx(-pitch) * Ry(yaw) * (x_in_head - look_at_head) + (0, 0, distance)
// with F = diag(1, -1, -1) turning the head frame (Y up, +Z toward the viewer) into the
// renderer's camera frame (y down, looking down +z).
struct TurntableView {
  double yaw_deg = 0;
  double pitch_deg = 0;
};

// count views on an n_pitch x n_yaw grid (row-major: pitch outer, ascending; yaw inner,
// ascending), n_pitch chosen so the grid's cells are close to square in degrees. When no
// divisor pair of count fits, the grid is made larger and `count` views are taken from it
// at evenly spaced indices. A range of zero width gives a single row/column.
std::vector<TurntableView> TurntableGrid(const TurntableOptions& options);

// What to render, as plain arrays in the head frame (metres).
struct TurntableScene {
  RenderMesh mesh;
  const Texture* texture = nullptr;  // may be null (untextured); not owned
  std::vector<Eigen::Vector3f> region_colors;  // T_seg colour per mesh.triangle_region label
  std::vector<std::string> region_names;       // same indexing, for the manifest
  // Landmarks for a view (given its camera; cam_from_world = cam_from_head), as points on
  // the mesh (triangle + barycentric, which makes visibility robust at silhouettes) or
  // head-frame positions. Empty function: no landmarks.
  std::function<absl::StatusOr<std::vector<SurfacePoint>>(const Camera&)> landmarks_for_view;
  // Framing: the camera looks at look_at_head; the bounding sphere of radius radius_m
  // (0: computed from the mesh around look_at_head) sets the distance.
  Eigen::Vector3d look_at_head = Eigen::Vector3d::Zero();
  double radius_m = 0;
};

struct TurntableSample {
  int index = 0;
  TurntableView view;
  Camera camera;                // intrinsics and cam_from_world = cam_from_head
  ImageF color;                 // 3 channels, linear [0, 1]
  ImageF segmentation;          // 3 channels, T_seg colours (antialiased)
  ImageU8 labels;               // region label per pixel, kBackgroundLabel outside
  ImageF uv;                    // 2 channels, glTF UV convention
  ImageU8 uv_mask;              // 1 where uv is valid
  std::vector<Eigen::Vector3f> landmarks_head;  // landmarks_for_view's points, head frame
  std::vector<ProjectedLandmark> landmarks;     // their projections and visibility
};

// The camera (intrinsics + cam_from_head) of one view.
Camera TurntableCamera(const TurntableScene& scene, const TurntableOptions& options,
                       const TurntableView& view);

// Renders every view and hands each sample to `sink` in order (so a whole turntable need
// not be held in memory). Stops at the first error from the sink.
absl::Status RenderTurntable(const TurntableScene& scene, const TurntableOptions& options,
                             const std::function<absl::Status(TurntableSample&&)>& sink,
                             const CancelToken* cancel = nullptr,
                             const ProgressFn& progress = {});

// Convenience: all samples in memory.
absl::StatusOr<std::vector<TurntableSample>> RenderTurntableSamples(
    const TurntableScene& scene, const TurntableOptions& options,
    const CancelToken* cancel = nullptr, const ProgressFn& progress = {});

// The scene for the template head (or a personalised/deformed head of the same topology
// when `positions` is given): region labels and T_seg colours from common/head, the 68
// markers (FrontalLandmarks68 for 17-67, the jaw line 0-16 picked on the silhouette of the
// view's own perspective projection with PickJawContour), framed on the head's bounding
// sphere around its bounding-box centre.
absl::StatusOr<TurntableScene> HeadTurntableScene(const head::HeadMesh& head,
                                                  const Eigen::Matrix3Xf* positions = nullptr,
                                                  const Texture* texture = nullptr);

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_TURNTABLE_H_

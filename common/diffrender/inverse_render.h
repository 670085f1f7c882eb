// Per-frame inverse rendering (METHOD.md §8): fits the rigid head pose and the 52 ARKit
// weights so the soft T_seg render matches a target segmentation image, by block coordinate
// descent (each epoch: pose, then the jaw-driving controls, then the rest), Adam per block,
// coarse to fine over an image pyramid.
#ifndef AVATAR_COMMON_DIFFRENDER_INVERSE_RENDER_H_
#define AVATAR_COMMON_DIFFRENDER_INVERSE_RENDER_H_

#include <memory>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/diffrender/seg_objective.h"
#include "common/util/cancel.h"

namespace avatar::diffrender {

// One pyramid level: the image is the target area-averaged by `downsample`.
struct SolveLevel {
  int downsample = 1;      // 1, 2, 4, ...; must divide the camera size
  int epochs = 2;          // block-coordinate epochs at this level
  double sigma_px = 0.5;   // soft-raster blur at this level, in this level's pixels
};

struct InverseRenderOptions {
  // Coarse to fine: by default 2 epochs each at a quarter, half and full resolution (32²,
  // 64², 128² for a 128² target). The blur is in each level's pixels, so coarse levels see a
  // wider basin; it is not raised further there because the cost of the soft raster grows
  // with (blur / triangle size)², which is largest at coarse levels. The finest level uses
  // 0.3 px, closer to the hard-edged images a decoder (or common/render) produces.
  std::vector<SolveLevel> levels = {{4, 2, 0.5}, {2, 2, 0.5}, {1, 2, 0.3}};
  int pose_steps = 6;  // Adam steps per epoch on the rigid pose
  int jaw_steps = 4;   // ... on jawOpen, jawLeft, jawRight, jawForward, mouthClose
  int rest_steps = 4;  // ... on the other 47 controls
  // Adam step sizes: each step moves the most sensitive parameter of a group (angles,
  // translation, jaw controls, other controls) by about this much early on, the others in
  // proportion to their gradients.
  double lr_angle_rad = 0.05;
  double lr_translation_m = 0.001;  // x and y (image plane)
  double lr_depth_m = 0.0005;       // z: weakly observable (scale), so smaller
  double lr_weight = 0.15;
  double lr_decay_per_epoch = 0.8;  // step sizes are multiplied by this after each epoch
  double adam_beta1 = 0.8;
  double adam_beta2 = 0.99;
  bool solve_translation = true;   // false: keep the initial translation
  // Return the iterate with the lowest loss at the finest level (the start, each finest-level
  // step's point and the last point) instead of the last one. Adam's steps do not shrink to
  // zero (lr_weight x decay^epochs is still ~0.05 at the end), so the last point is wherever
  // the last step left it around the minimum; the best one never scores worse than the start.
  bool keep_best = true;
  SoftRasterOptions raster;        // sigma_px is overridden per level
  absl::Status Validate() const;
};

struct FrameSolve {
  PoseParams pose = PoseParams::Zero();
  Eigen::VectorXf weights;     // kNumArkitShapes, in [0, 1]
  double initial_loss = 0;     // at the start, finest level (landmark term included)
  double final_loss = 0;       // at the result, finest level (landmark term included)
  double initial_landmark_loss = 0;  // the landmark term alone (0 without an anchor)
  double final_landmark_loss = 0;
  render::ImageF initial_render;  // F_seg at the start, finest level (the target's size)
  int iterations = 0;          // gradient evaluations over all levels
  // Which finest-level point `keep_best` returned: 0 the start, k the point of the k-th
  // gradient evaluation (1-based, over all levels), iterations + 1 the last point.
  int best_iteration = 0;
};

// The jaw-driving controls solved in the second block of each epoch.
const std::vector<int>& JawDrivingControls();

class InverseRenderer {
 public:
  // rig and mesh must outlive the solver; camera is the target's camera.
  static absl::StatusOr<std::unique_ptr<InverseRenderer>> Create(
      const rig::Rig& rig, const head::HeadMesh& mesh, const render::Camera& camera,
      const InverseRenderOptions& options = {});

  // Adds the landmark term (seg_objective.h) to every later Solve: the anchor is given in
  // the camera's pixels and moved to each pyramid level's; weight 0 removes it.
  absl::Status SetLandmarkAnchor(const LandmarkAnchor& anchor);

  // Solves one frame from initial_pose / initial_weights (empty: all zero, the neutral face).
  // target: camera-sized RGB float image (see ImageFromBgr); mask may be null.
  absl::StatusOr<FrameSolve> Solve(const render::ImageF& target, const render::ImageF* mask,
                                   const PoseParams& initial_pose,
                                   const Eigen::VectorXf& initial_weights,
                                   const CancelToken* cancel = nullptr,
                                   const ProgressFn& progress = {});

 private:
  InverseRenderer() = default;
  InverseRenderOptions options_;
  render::Camera camera_;
  std::vector<std::unique_ptr<SegObjective>> objectives_;  // one per level
};

// Area average by an integer factor that divides the size (any channel count).
absl::StatusOr<render::ImageF> Downsample(const render::ImageF& image, int factor);
// The same camera for an image `factor` times smaller (pixel centres stay consistent).
render::Camera DownsampleCamera(const render::Camera& camera, int factor);

}  // namespace avatar::diffrender

#endif  // AVATAR_COMMON_DIFFRENDER_INVERSE_RENDER_H_

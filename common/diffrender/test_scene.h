// Shared fixture for the diffrender tests and benchmark: the real template head and ARKit rig
// (loaded once), a face-framing camera, and hard-renderer (common/render) T_seg targets.
#ifndef AVATAR_COMMON_DIFFRENDER_TEST_SCENE_H_
#define AVATAR_COMMON_DIFFRENDER_TEST_SCENE_H_

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "common/diffrender/seg_objective.h"
#include "common/head/head_mesh.h"
#include "common/render/camera.h"
#include "common/render/image.h"
#include "common/rig/rig.h"

namespace avatar::diffrender::testing {

struct Scene {
  head::HeadMesh mesh;
  rig::Rig rig;
};

// Loads the head and rig on first use (NOT_FOUND when the canonical mesh asset is missing).
absl::StatusOr<const Scene*> GetScene();

// A size x size camera 0.6 m in front of the face looking at it (20° horizontal FOV), with
// world = camera-facing head frame (world_from_head = identity at the neutral pose).
render::Camera FaceCamera(int size);

// T_seg render of the posed rig by the hard rasteriser (supersampling 1..4).
absl::StatusOr<render::ImageF> HardSegRender(const Scene& scene, const render::Camera& camera,
                                             const PoseParams& pose,
                                             const Eigen::VectorXf& weights, int supersampling);

}  // namespace avatar::diffrender::testing

#endif  // AVATAR_COMMON_DIFFRENDER_TEST_SCENE_H_

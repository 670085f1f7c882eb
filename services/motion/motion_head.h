// The head a TrackMotion job animates: the avatar's personalised mesh (from its GLB, template
// topology) or the template head, with the ARKit rig built on it.
#ifndef AVATAR_SERVICES_MOTION_MOTION_HEAD_H_
#define AVATAR_SERVICES_MOTION_MOTION_HEAD_H_

#include <string>

#include "absl/status/statusor.h"
#include <Eigen/Geometry>

#include "common/head/head_mesh.h"
#include "common/motion/performance.h"
#include "common/render/render_mesh.h"
#include "common/rig/rig.h"
#include "services/stage/stage.h"

namespace avatar {

struct MotionHead {
  head::HeadMesh mesh;
  rig::Rig rig;
  std::string glb;  // the GLB to animate: the avatar's, or the exported template
  bool is_avatar = false;
  // The avatar's base-colour image as stored in its GLB (PNG bytes; empty for the
  // template). DecodeTexture turns it into a render texture where one is needed.
  std::string texture_image;
};

// INVALID_ARGUMENT when the bytes are not an image OpenCV can decode.
absl::StatusOr<render::Texture> DecodeTexture(const std::string& encoded);

// FAILED_PRECONDITION when the avatar's GLB is not one of ours (no rig, other topology).
absl::StatusOr<MotionHead> LoadMotionHead(const StageContext& ctx);

// cam_from_head (a fit's camera) <-> the performance pose (motion/performance.h: parent =
// a frontal camera's frame in head axes, parent_from_head = F * cam_from_head with
// F = diag(1, -1, -1), R = Ry(yaw) Rx(pitch) Rz(roll)).
void PoseFromCamera(const Eigen::Isometry3d& cam_from_head, motion::FrameSolve* frame);
Eigen::Isometry3d CameraFromPose(const motion::FrameSolve& frame);

}  // namespace avatar

#endif  // AVATAR_SERVICES_MOTION_MOTION_HEAD_H_

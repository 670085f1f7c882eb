#include "services/motion/motion_head.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgcodecs.hpp>

#include "absl/strings/str_cat.h"
#include "common/gltf/gltf_export.h"
#include "common/gltf/gltf_load.h"
#include "common/head/template_head.h"
#include "common/texture/texture_image.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

// Head frame (+Y up, +Z toward the viewer) <-> camera frame (y down, looking down +z).
const Eigen::Matrix3d& Flip() {
  static const Eigen::Matrix3d f = Eigen::Vector3d(1, -1, -1).asDiagonal();
  return f;
}

}  // namespace

void PoseFromCamera(const Eigen::Isometry3d& cam_from_head, motion::FrameSolve* f) {
  const Eigen::Matrix3d r = Flip() * cam_from_head.linear();
  f->pitch_deg = std::asin(std::clamp(-r(1, 2), -1.0, 1.0)) * kRadToDeg;
  f->yaw_deg = std::atan2(r(0, 2), r(2, 2)) * kRadToDeg;
  f->roll_deg = std::atan2(r(1, 0), r(1, 1)) * kRadToDeg;
  f->translation_m = Flip() * cam_from_head.translation();
}

Eigen::Isometry3d CameraFromPose(const motion::FrameSolve& f) {
  const double d = M_PI / 180.0;
  Eigen::Isometry3d parent_from_head = Eigen::Isometry3d::Identity();
  parent_from_head.linear() = (Eigen::AngleAxisd(f.yaw_deg * d, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(f.pitch_deg * d, Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(f.roll_deg * d, Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
  parent_from_head.translation() = f.translation_m;
  Eigen::Isometry3d cam_from_parent = Eigen::Isometry3d::Identity();
  cam_from_parent.linear() = Flip();
  return cam_from_parent * parent_from_head;
}

absl::StatusOr<render::Texture> DecodeTexture(const std::string& encoded) {
  const cv::Mat bgr = cv::imdecode(std::vector<uchar>(encoded.begin(), encoded.end()),
                                   cv::IMREAD_COLOR);
  if (bgr.empty()) return absl::InvalidArgumentError("the texture image cannot be decoded");
  return texture::TextureFromBgr8(bgr);
}

absl::StatusOr<MotionHead> LoadMotionHead(const StageContext& ctx) {
  MotionHead h;
  ASSIGN_OR_RETURN(h.mesh, head::LoadTemplateHead());
  auto key = ctx.Input("avatar");
  if (key.ok()) {
    ASSIGN_OR_RETURN(h.glb, ctx.store->Get(*key));
    auto parsed = gltf::ParseAvatarGlb(h.glb);
    if (!parsed.ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat("the avatar cannot be animated: ", parsed.status().message()));
    }
    if (parsed->num_vertices != h.mesh.num_vertices()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the avatar is not one of ours: ", parsed->num_vertices, " vertices, the template has ",
          h.mesh.num_vertices()));
    }
    h.mesh.positions = parsed->neutral;
    h.is_avatar = true;
    h.texture_image = std::move(parsed->texture_image);
  }
  ASSIGN_OR_RETURN(h.rig, rig::BuildArkitRig(h.mesh));
  if (!h.is_avatar) {
    ASSIGN_OR_RETURN(h.glb, gltf::ExportAvatarGlb(h.mesh, h.rig, nullptr, {}));
  }
  return h;
}

}  // namespace avatar

#include "common/render/camera.h"

#include <cmath>

#include "absl/strings/str_format.h"

namespace avatar::render {

Camera Camera::FromFov(int width, int height, double fov_x_deg,
                       const Eigen::Isometry3d& cam_from_world) {
  Camera cam;
  cam.width = width;
  cam.height = height;
  cam.fx = 0.5 * width / std::tan(0.5 * fov_x_deg * M_PI / 180.0);
  cam.fy = cam.fx;
  cam.cx = 0.5 * (width - 1);
  cam.cy = 0.5 * (height - 1);
  cam.cam_from_world = cam_from_world;
  return cam;
}

absl::Status Camera::Validate() const {
  if (width < 1 || height < 1 || width > 16384 || height > 16384) {
    return absl::InvalidArgumentError(
        absl::StrFormat("camera size %dx%d must be within 1..16384", width, height));
  }
  if (!(fx > 0) || !(fy > 0) || !std::isfinite(fx) || !std::isfinite(fy)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("camera focal lengths must be positive and finite, got fx=%g fy=%g",
                        fx, fy));
  }
  if (!std::isfinite(cx) || !std::isfinite(cy)) {
    return absl::InvalidArgumentError("camera principal point must be finite");
  }
  if (!(near_m > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("camera near_m must be > 0, got %g", near_m));
  }
  if (!cam_from_world.matrix().allFinite()) {
    return absl::InvalidArgumentError("camera cam_from_world must be finite");
  }
  return absl::OkStatus();
}

Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                         const Eigen::Vector3d& up) {
  // Camera axes in world coordinates: z forward, y down, x right (x = y cross z).
  const Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d y = -(up - up.dot(z) * z);
  if (y.norm() < 1e-12) y = z.unitOrthogonal();
  y.normalize();
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Matrix3d world_from_cam_rot;
  world_from_cam_rot.col(0) = x;
  world_from_cam_rot.col(1) = y;
  world_from_cam_rot.col(2) = z;
  Eigen::Isometry3d world_from_cam = Eigen::Isometry3d::Identity();
  world_from_cam.linear() = world_from_cam_rot;
  world_from_cam.translation() = eye;
  return world_from_cam.inverse();
}

}  // namespace avatar::render

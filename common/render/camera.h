// Perspective pinhole camera for the software renderer.
// Conventions (same as OpenCV): camera frame is right-handed with x right, y down and the
// camera looking down +Z. Image coordinates are continuous pixels with pixel (i, j)'s
// centre at (i, j) (so it covers [i-0.5, i+0.5) x [j-0.5, j+0.5)), x right, y down:
//   u = fx * x / z + cx,   v = fy * y / z + cy   for x_in_cam = cam_from_world * x_in_world.
#ifndef AVATAR_COMMON_RENDER_CAMERA_H_
#define AVATAR_COMMON_RENDER_CAMERA_H_

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"

namespace avatar::render {

struct Camera {
  int width = 128;          // image size in pixels
  int height = 128;
  double fx = 128.0;        // focal lengths in pixels
  double fy = 128.0;
  double cx = 63.5;         // principal point in pixels ((width-1)/2 is the image centre)
  double cy = 63.5;
  double near_m = 0.01;     // near clipping distance along +Z (metres, or mesh units)
  // Rigid transform taking points from the world (mesh) frame to the camera frame.
  Eigen::Isometry3d cam_from_world = Eigen::Isometry3d::Identity();

  // A camera of the given size whose horizontal field of view is fov_x_deg, principal
  // point at the image centre, square pixels.
  static Camera FromFov(int width, int height, double fov_x_deg,
                        const Eigen::Isometry3d& cam_from_world);

  // Pixel coordinates of a camera-frame point (z must be > 0).
  Eigen::Vector2d ProjectCam(const Eigen::Vector3d& x_in_cam) const {
    return {fx * x_in_cam.x() / x_in_cam.z() + cx, fy * x_in_cam.y() / x_in_cam.z() + cy};
  }
  Eigen::Matrix3d K() const {
    Eigen::Matrix3d k;
    k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
    return k;
  }

  absl::Status Validate() const;
};

// cam_from_world for a camera at `eye` looking at `target`, with image "up" (-y) as
// close to `up` as possible. All in world coordinates.
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                         const Eigen::Vector3d& up);

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_CAMERA_H_

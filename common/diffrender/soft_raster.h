// Differentiable soft rasteriser of flat per-triangle colours (METHOD.md §8): each triangle
// covers a pixel with D = sigmoid(signed distance / sigma) (SoftRas-style), and coverages are
// composited additively with a soft depth test, so adjacent triangles (whose sigmoids sum to 1
// across a shared edge) tile the surface without seams and an occluder's soft edge shows the
// surface behind it. Forward renders an H x W x 3 float image; Backward turns dLoss/dImage
// into dLoss/d(camera-frame vertices).
#ifndef AVATAR_COMMON_DIFFRENDER_SOFT_RASTER_H_
#define AVATAR_COMMON_DIFFRENDER_SOFT_RASTER_H_

#include <memory>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "common/render/camera.h"
#include "common/render/image.h"

namespace avatar::diffrender {

struct SoftRasterOptions {
  // Edge blur in pixels: coverage = sigmoid(signed distance to the triangle / sigma_px).
  // Smaller is closer to a hard render; larger widens the basin of the gradients.
  double sigma_px = 0.5;
  // Soft depth test (camera-frame units, metres). Triangle f's weight is
  // a_f = D_f (1 - min(1, sum_j D_j ramp(z_f - z_j))) with ramp 0 below occlusion_offset_m
  // (same surface: neighbours do not occlude each other) rising linearly to 1 over
  // depth_softness_m (the paper's gamma); image = sum a_f c_f + (1 - sum a_f) background.
  double occlusion_offset_m = 2e-3;
  double depth_softness_m = 2e-3;
  // Coverage floor c: a triangle's coverage D is used as (D - c) / (1 - c), so it reaches 0
  // (and the triangle can be skipped without a jump) at the bounding-box culling margin
  // sigma_px * log(1 / c - 1) outside its edges. In (0, 0.1].
  double min_coverage = 1e-2;
  bool cull_back_faces = true;   // front faces are counter-clockwise seen from outside
  Eigen::Vector3f background{0.f, 0.f, 0.f};
  int tile_size = 16;            // screen tiles for triangle binning and threading (4..256)
  int num_threads = 0;           // 0: std::thread::hardware_concurrency()
  absl::Status Validate() const;
};

// Pixel coordinates (u, v) and camera depth z of a camera-frame point (camera.h convention).
inline Eigen::Vector3d ProjectToScreen(const render::Camera& camera, const Eigen::Vector3d& x) {
  return {camera.fx * x.x() / x.z() + camera.cx, camera.fy * x.y() / x.z() + camera.cy, x.z()};
}

// Holds scratch buffers and a thread pool. Forward keeps what Backward needs, so call
// Backward after the Forward it differentiates. Not thread-safe.
class SoftRasterizer {
 public:
  SoftRasterizer();
  ~SoftRasterizer();

  // cam_points: 3 x V camera-frame vertices; triangles: 3 x F indices (CCW from outside);
  // triangle_colors: 3 x F. Only the camera's intrinsics and size are used (the points are
  // already in its frame). Triangles with a vertex closer than camera.near_m are dropped.
  // *image becomes width x height x 3.
  absl::Status Forward(const Eigen::Matrix3Xd& cam_points, const Eigen::Matrix3Xi& triangles,
                       const Eigen::Matrix3Xf& triangle_colors, const render::Camera& camera,
                       const SoftRasterOptions& options, render::ImageF* image);

  // d_image: dLoss/dImage, same size as the last Forward's image. Writes dLoss/d cam_points
  // (3 x V). d_screen (may be null) gets dLoss/d(u, v, z) per vertex before the projection.
  absl::Status Backward(const render::ImageF& d_image, Eigen::Matrix3Xd* d_cam_points,
                        Eigen::Matrix3Xd* d_screen = nullptr);

  // Pixel-triangle pairs evaluated by the last Forward (a cost measure for benchmarks).
  long long last_pair_count() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace avatar::diffrender

#endif  // AVATAR_COMMON_DIFFRENDER_SOFT_RASTER_H_

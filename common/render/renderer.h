// CPU software renderer: z-buffer rasterisation of a RenderMesh through a pinhole Camera,
// with supersampled antialiasing, threaded over screen tiles. One render produces shaded
// colour, the segmentation image (T_seg) with a label image, the UV image U(I) with a valid
// mask, depth, normals, triangle ids with barycentrics, and projected landmarks.
#ifndef AVATAR_COMMON_RENDER_RENDERER_H_
#define AVATAR_COMMON_RENDER_RENDERER_H_

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/render/camera.h"
#include "common/render/image.h"
#include "common/render/render_mesh.h"

namespace avatar::render {

inline constexpr uint8_t kBackgroundLabel = 255;

struct RenderOptions {
  // Antialiasing: S x S samples per pixel (1..4), box-filtered into colour, coverage and
  // segmentation. Geometric outputs (uv, depth, normals, ids) are not blended: they come
  // from the pixel's representative triangle (see RenderOutputs).
  int supersampling = 2;
  Eigen::Vector3f background{0.f, 0.f, 0.f};  // colour and segmentation background
  // Unit direction towards a directional light, in the camera frame (x right, y down,
  // z forward): the default light comes from the upper left, slightly behind the camera.
  Eigen::Vector3f light_dir_cam{-0.3f, -0.4f, -0.866f};
  float ambient = 0.35f;   // shade = albedo * (ambient + diffuse * max(0, n . light))
  float diffuse = 0.65f;
  Eigen::Vector3f untextured_albedo{0.8f, 0.8f, 0.8f};  // when no texture or no uvs
  bool cull_back_faces = true;  // front faces are counter-clockwise seen from outside

  // Which outputs to fill (disabled ones are left empty).
  bool output_color = true;
  bool output_segmentation = true;  // segmentation colours and labels
  bool output_uv = true;            // uv and uv_mask
  bool output_depth = true;
  bool output_normals = true;
  bool output_triangle_ids = true;  // triangle_id and barycentrics

  // Landmark visibility: a landmark is occluded when the surface seen at its pixel is
  // closer than its own depth by more than abs + rel * depth (mesh units).
  float landmark_depth_tolerance_abs = 1e-3f;
  float landmark_depth_tolerance_rel = 1e-2f;

  int tile_size = 32;   // tile edge in output pixels (8..512)
  int num_threads = 0;  // 0: std::thread::hardware_concurrency()

  absl::Status Validate() const;
};

// A point on or near the mesh to project: on triangle `triangle` at barycentric
// coordinates `barycentric` (weights of its vertices 0, 1, 2) when triangle >= 0,
// otherwise the mesh-frame 3D point `position`.
struct SurfacePoint {
  int triangle = -1;
  Eigen::Vector3f barycentric = Eigen::Vector3f::Zero();
  Eigen::Vector3f position = Eigen::Vector3f::Zero();
};

struct ProjectedLandmark {
  Eigen::Vector2f pixel = Eigen::Vector2f::Zero();  // continuous image coords (camera.h)
  float depth = 0;       // camera-frame z
  bool in_front = false;  // z > near
  // In front, inside the image, and not occluded by the rendered surface.
  bool visible = false;
};

// Per-pixel outputs. Each pixel has a "representative triangle": among the triangles seen
// by its S x S samples, the nearest one containing the pixel centre; when none contains it
// (silhouettes), the one covering most samples, or none when background covers more (ties
// go to the surface). uv, depth, normals, triangle_id, barycentrics and labels are that
// triangle's values at the pixel centre (barycentrics clamped onto the triangle), so they
// are never blends of two surfaces. colour, segmentation and coverage are antialiased
// (MSAA-style: each distinct triangle in a pixel is shaded once at the pixel centre and
// weighted by its sample count).
struct RenderOutputs {
  ImageF color;            // 3 channels, linear RGB, antialiased over options.background
  ImageF coverage;         // 1 channel, fraction of samples covered by the mesh
  ImageF segmentation;     // 3 channels, region colours, antialiased (T_seg)
  ImageU8 labels;          // 1 channel, representative triangle's region, else 255
  ImageF uv;               // 2 channels, texture coordinates (0 where invalid)
  ImageU8 uv_mask;         // 1 channel, 1 where the pixel has a representative triangle
  ImageF depth;            // 1 channel, camera-frame z (0 for background)
  ImageF normals;          // 3 channels, unit normal in the camera frame (0 for background)
  ImageI32 triangle_id;    // 1 channel, -1 for background
  ImageF barycentrics;     // 3 channels, weights of the triangle's vertices 0, 1, 2
  std::vector<ProjectedLandmark> landmarks;  // one per requested SurfacePoint
};

// Holds the thread pool and scratch buffers so repeated renders do not allocate.
// Not thread-safe: use one Renderer per thread.
class Renderer {
 public:
  Renderer();
  ~Renderer();

  // region_colors (may be null: all regions white) are indexed by mesh.triangle_region.
  // texture may be null (untextured_albedo). Image size comes from the camera.
  // Reuses *out's buffers.
  absl::Status Render(const RenderMesh& mesh, const Camera& camera, const Texture* texture,
                      const std::vector<Eigen::Vector3f>* region_colors,
                      const RenderOptions& options, absl::Span<const SurfacePoint> landmarks,
                      RenderOutputs* out);

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// One-shot convenience over Renderer.
absl::StatusOr<RenderOutputs> Render(const RenderMesh& mesh, const Camera& camera,
                                     const Texture* texture,
                                     const std::vector<Eigen::Vector3f>* region_colors,
                                     const RenderOptions& options,
                                     absl::Span<const SurfacePoint> landmarks = {});

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_RENDERER_H_

// Internals of the software renderer shared by its translation units (triangle setup and
// rasterisation in raster.cc, the per-pixel resolve and landmarks in resolve.cc). Not a
// public API.
#ifndef AVATAR_COMMON_RENDER_RENDER_INTERNAL_H_
#define AVATAR_COMMON_RENDER_RENDER_INTERNAL_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/types/span.h"
#include "common/render/camera.h"
#include "common/render/render_mesh.h"
#include "common/render/renderer.h"

namespace avatar::render::internal {

// Vertices snap to 1/256 of a sample; edge functions are exact 64-bit integers, so the
// top-left rule gives watertight, never double-covered shared edges.
inline constexpr int kSubpixelBits = 8;
inline constexpr int kMaxSampleGrid = 1 << 15;  // keeps fixed-point products far from overflow
inline constexpr int kTrianglesPerChunk = 1024;

// Per vertex, camera frame: texture coordinates, unit normal and depth.
struct VertexAttr {
  float u, v;
  float nx, ny, nz;
  float z;
};

// Per mesh triangle, for the resolve pass: unnormalised perspective-correct barycentrics
// b'_i = m[3i] u + m[3i+1] v + m[3i+2] at output pixel (u, v) (b = b' / sum b'), and
// inverse depth 1/z = pa u + pb v + pc. Derivation: for camera-frame vertices V_i and the
// pixel ray d(u, v) = K^-1 (u, v, 1), b' = (V_j x V_k) . d and 1/z = sum(b') / det(V).
struct TriAttr {
  float m[9];
  float pa, pb, pc;
  int32_t v[3];
  float seg_rgb[3];
  uint8_t label;
  bool valid;
};

// Per vertex: outcode against the near plane and guard band (bit k: outside plane k), and
// fixed-point sample-grid position (valid when code == 0).
struct ProjectedVertex {
  int64_t x, y;
  int code;
};

struct RasterTri {
  int64_t x[3], y[3];   // fixed-point sample-grid coordinates, positive orientation
  float za, zb, zc;     // 1/z = za * sx + zb * sy + zc at integer sample (sx, sy)
  int tri;
  int min_x, min_y, max_x, max_y;  // inclusive sample bounding box, clamped to the grid
};

// Everything one render needs, shared read-only by the workers (attrs is written only
// by SetupTriangle, each triangle by one worker).
struct Frame {
  const RenderMesh* mesh;
  const Camera* cam;
  const Texture* texture;  // null: untextured
  const RenderOptions* opt;
  const Eigen::Matrix3Xf* cam_pos;
  const VertexAttr* verts;
  const ProjectedVertex* projected;
  TriAttr* attrs;
  const std::vector<Eigen::Vector3f>* region_colors;  // may be null
  int S;             // supersampling
  int sw, sh;        // sample grid size
  double guard_px;   // guard band around the image, output pixels
};

// Outcodes and snapped sample positions of vertices [begin, end).
void ProjectVertices(const Frame& f, int begin, int end, ProjectedVertex* out);

// Culls and clips triangle t (using f.projected); fills attrs[t] and appends its rasterisable
// pieces to *out.
void SetupTriangle(const Frame& f, int t, std::vector<RasterTri>* out);

// Rasterises one triangle into the sample rectangle [x0, x1) x [y0, y1) of the sample
// buffers (row stride sw), keeping the nearest surface per sample.
void RasterizeInto(const RasterTri& rt, int x0, int y0, int x1, int y1, int sw, float* zbuf,
                   int32_t* idbuf);

// Resolves output pixels [px0, px1) x [py0, py1) from the sample buffers; writes the
// representative triangle per pixel to rep_buf.
void ResolveTile(const Frame& f, int px0, int py0, int px1, int py1, const float* zbuf,
                 const int32_t* idbuf, int32_t* rep_buf, RenderOutputs* out);

void ProjectLandmarks(const Frame& f, absl::Span<const SurfacePoint> landmarks,
                      const int32_t* rep_buf, std::vector<ProjectedLandmark>* out);

}  // namespace avatar::render::internal

#endif  // AVATAR_COMMON_RENDER_RENDER_INTERNAL_H_

// Inputs of the software renderer: a triangle mesh given as plain Eigen arrays (so the
// renderer does not depend on the head model or rig), and an RGB texture with bilinear
// sampling.
#ifndef AVATAR_COMMON_RENDER_RENDER_MESH_H_
#define AVATAR_COMMON_RENDER_RENDER_MESH_H_

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/render/image.h"

namespace avatar::render {

// Triangles are counter-clockwise seen from outside (front faces), as in glTF/OpenGL.
struct RenderMesh {
  Eigen::Matrix3Xf positions;   // per vertex, world (mesh) frame
  Eigen::Matrix2Xf uvs;         // per vertex, may be empty (then no UV image / texture)
  Eigen::Matrix3Xi triangles;   // vertex indices
  Eigen::Matrix3Xf normals;     // per vertex, optional: computed (area-weighted) if empty
  // Region label per triangle, optional (empty: every triangle has region 0). Labels index
  // the region_colors passed to Render(); 255 is reserved for "background".
  std::vector<uint8_t> triangle_region;

  int num_vertices() const { return static_cast<int>(positions.cols()); }
  int num_triangles() const { return static_cast<int>(triangles.cols()); }
  absl::Status Validate() const;
};

// Area-weighted per-vertex normals (unit length; zero for isolated vertices).
Eigen::Matrix3Xf ComputeVertexNormals(const Eigen::Matrix3Xf& positions,
                                      const Eigen::Matrix3Xi& triangles);

// RGB texture, linear floats in [0, 1]. UV convention (glTF): (0, 0) is the top-left
// corner of the image, u grows to the right and v downwards; texel (i, j)'s centre is at
// ((i + 0.5) / width, (j + 0.5) / height). Sampling is bilinear and clamps at the border.
struct Texture {
  int width = 0;
  int height = 0;
  std::vector<float> rgb;  // width * height * 3, row-major

  absl::Status Validate() const;
  // Bilinear sample at uv; writes 3 floats. Inline: it runs once per shaded pixel.
  void Sample(float u, float v, float* out_rgb) const {
    // Clamp first so that NaN or huge uvs cannot overflow the integer conversion.
    // (Written so that NaN maps to -1.)
    u = u > -1.0f ? (u < 2.0f ? u : 2.0f) : -1.0f;
    v = v > -1.0f ? (v < 2.0f ? v : 2.0f) : -1.0f;
    const float x = u * width - 0.5f;
    const float y = v * height - 0.5f;
    // floor() by truncation and fix-up: avoids a libm call on targets without SSE4.1.
    int xi = static_cast<int>(x), yi = static_cast<int>(y);
    xi -= x < xi;
    yi -= y < yi;
    const float ax = x - xi, ay = y - yi;
    const int x0 = std::clamp(xi, 0, width - 1), x1 = std::clamp(xi + 1, 0, width - 1);
    const int y0 = std::clamp(yi, 0, height - 1), y1 = std::clamp(yi + 1, 0, height - 1);
    const float* r0 = &rgb[static_cast<size_t>(y0) * width * 3];
    const float* r1 = &rgb[static_cast<size_t>(y1) * width * 3];
    const float w00 = (1 - ax) * (1 - ay), w10 = ax * (1 - ay), w01 = (1 - ax) * ay,
                w11 = ax * ay;
    for (int c = 0; c < 3; ++c) {
      out_rgb[c] = w00 * r0[x0 * 3 + c] + w10 * r0[x1 * 3 + c] + w01 * r1[x0 * 3 + c] +
                   w11 * r1[x1 * 3 + c];
    }
  }
};

// Texture from an image with 1 (grey), 3 (RGB) or 4 (RGBA, alpha dropped) channels; 8-bit
// values are divided by 255. INVALID_ARGUMENT for other channel counts or an empty image.
absl::StatusOr<Texture> TextureFromImage(const ImageF& image);
absl::StatusOr<Texture> TextureFromImage(const ImageU8& image);

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_RENDER_MESH_H_

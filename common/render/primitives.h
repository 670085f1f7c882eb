// Procedural meshes (plane, cube, UV sphere) with UVs, for renderer tests, benchmarks and
// anyone needing a quick synthetic surface. Front faces are counter-clockwise from outside.
#ifndef AVATAR_COMMON_RENDER_PRIMITIVES_H_
#define AVATAR_COMMON_RENDER_PRIMITIVES_H_

#include "common/render/render_mesh.h"

namespace avatar::render {

// Square in the z = 0 plane, x and y in [-half_size, half_size], facing +z, split into
// cells x cells quads. uv = ((x + h) / 2h, (h - y) / 2h): u right, v down (glTF), so the
// texture appears upright to a camera looking down -z with y up.
RenderMesh MakePlane(float half_size, int cells);

// Axis-aligned cube centred at the origin; each face is its own region (0..5: +x -x +y -y
// +z -z) with its own UV square in a 3x2 atlas.
RenderMesh MakeCube(float half_size);

// UV sphere centred at the origin: `rings` latitude bands and `segments` longitudes
// ((rings - 1) * (segments + 1) + 2 vertices with the UV seam duplicated,
// 2 * (rings - 1) * segments triangles), analytic normals.
// Region = latitude band index * 4 / rings (0..3, top to bottom).
RenderMesh MakeSphere(float radius, int rings, int segments);

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_PRIMITIVES_H_

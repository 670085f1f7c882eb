#include "common/render/primitives.h"

#include <cmath>

namespace avatar::render {

RenderMesh MakePlane(float half_size, int cells) {
  RenderMesh m;
  const int n = cells + 1;
  m.positions.resize(3, n * n);
  m.uvs.resize(2, n * n);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const float u = static_cast<float>(i) / cells, v = static_cast<float>(j) / cells;
      m.positions.col(j * n + i) << (2 * u - 1) * half_size, (1 - 2 * v) * half_size, 0.f;
      m.uvs.col(j * n + i) << u, v;
    }
  }
  m.triangles.resize(3, 2 * cells * cells);
  int t = 0;
  for (int j = 0; j < cells; ++j) {
    for (int i = 0; i < cells; ++i) {
      const int a = j * n + i, b = a + 1, c = a + n, d = c + 1;  // a top-left, d bottom-right
      // Seen from +z (x right, y up), a->c->b is counter-clockwise.
      m.triangles.col(t++) << a, c, b;
      m.triangles.col(t++) << b, c, d;
    }
  }
  m.triangle_region.assign(m.triangles.cols(), 0);
  return m;
}

RenderMesh MakeCube(float h) {
  RenderMesh m;
  m.positions.resize(3, 24);
  m.uvs.resize(2, 24);
  m.triangles.resize(3, 12);
  m.triangle_region.resize(12);
  // For each face: normal axis, sign, and the two in-plane axes (right, up) seen from outside.
  const Eigen::Vector3f normals[6] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                      {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  const Eigen::Vector3f ups[6] = {{0, 1, 0}, {0, 1, 0}, {0, 0, -1},
                                  {0, 0, 1}, {0, 1, 0}, {0, 1, 0}};
  for (int f = 0; f < 6; ++f) {
    const Eigen::Vector3f n = normals[f], up = ups[f];
    const Eigen::Vector3f right = up.cross(n);
    const float u0 = (f % 3) / 3.0f, v0 = (f / 3) / 2.0f;
    const float corners[4][2] = {{-1, 1}, {1, 1}, {-1, -1}, {1, -1}};  // tl tr bl br
    for (int k = 0; k < 4; ++k) {
      const int vi = f * 4 + k;
      m.positions.col(vi) = h * (n + corners[k][0] * right + corners[k][1] * up);
      m.uvs.col(vi) << u0 + (corners[k][0] + 1) / 2 / 3.0f,
          v0 + (1 - corners[k][1]) / 2 / 2.0f;
    }
    const int tl = f * 4, tr = tl + 1, bl = tl + 2, br = tl + 3;
    m.triangles.col(2 * f) << tl, bl, tr;
    m.triangles.col(2 * f + 1) << tr, bl, br;
    m.triangle_region[2 * f] = m.triangle_region[2 * f + 1] = static_cast<uint8_t>(f);
  }
  return m;
}

RenderMesh MakeSphere(float radius, int rings, int segments) {
  RenderMesh m;
  // Each ring repeats its first vertex at u = 1 so UVs do not wrap across the seam.
  const int per_ring = segments + 1;
  const int nv = (rings - 1) * per_ring + 2;
  m.positions.resize(3, nv);
  m.uvs.resize(2, nv);
  m.positions.col(0) << 0, radius, 0;
  m.uvs.col(0) << 0.5f, 0;
  for (int r = 1; r < rings; ++r) {
    const float theta = static_cast<float>(M_PI) * r / rings;  // from +y down
    for (int s = 0; s <= segments; ++s) {
      const float phi = 2 * static_cast<float>(M_PI) * s / segments;
      const int vi = 1 + (r - 1) * per_ring + s;
      m.positions.col(vi) << radius * std::sin(theta) * std::sin(phi),
          radius * std::cos(theta), radius * std::sin(theta) * std::cos(phi);
      m.uvs.col(vi) << static_cast<float>(s) / segments, static_cast<float>(r) / rings;
    }
  }
  m.positions.col(nv - 1) << 0, -radius, 0;
  m.uvs.col(nv - 1) << 0.5f, 1;
  const int nt = 2 * (rings - 1) * segments;
  m.triangles.resize(3, nt);
  m.triangle_region.resize(nt);
  int t = 0;
  auto ring_v = [&](int r, int s) { return 1 + (r - 1) * per_ring + s; };
  auto region = [&](int band) { return static_cast<uint8_t>(band * 4 / rings); };
  for (int s = 0; s < segments; ++s) {  // top cap
    m.triangle_region[t] = region(0);
    m.triangles.col(t++) << 0, ring_v(1, s), ring_v(1, s + 1);
  }
  for (int r = 1; r + 1 < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      const int a = ring_v(r, s), b = ring_v(r, s + 1), c = ring_v(r + 1, s),
                d = ring_v(r + 1, s + 1);
      m.triangle_region[t] = region(r);
      m.triangles.col(t++) << a, c, b;
      m.triangle_region[t] = region(r);
      m.triangles.col(t++) << b, c, d;
    }
  }
  for (int s = 0; s < segments; ++s) {  // bottom cap
    m.triangle_region[t] = region(rings - 1);
    m.triangles.col(t++) << nv - 1, ring_v(rings - 1, s + 1), ring_v(rings - 1, s);
  }
  // Analytic normals: computed ones would differ on the two sides of the UV seam.
  m.normals = m.positions / radius;
  return m;
}

}  // namespace avatar::render

// Triangle setup (camera transform, back-face culling, near-plane and guard-band
// clipping) and fixed-point edge-function rasterisation into the sample z-buffer.
#include <algorithm>
#include <cmath>

#include "common/render/render_internal.h"

namespace avatar::render::internal {
namespace {

constexpr double kSubpixel = 1 << kSubpixelBits;

// Sutherland-Hodgman clip of a camera-frame polygon against plane n . p + w >= 0.
int ClipPolygon(const Eigen::Vector4d& plane, const Eigen::Vector3d* in, int n,
                Eigen::Vector3d* out) {
  int m = 0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d& a = in[i];
    const Eigen::Vector3d& b = in[(i + 1) % n];
    const double da = plane.head<3>().dot(a) + plane[3];
    const double db = plane.head<3>().dot(b) + plane[3];
    if (da >= 0) out[m++] = a;
    if ((da >= 0) != (db >= 0)) out[m++] = a + (b - a) * (da / (da - db));
  }
  return m;
}

// Fixed-point sample coordinates of a triangle's corners.
void EmitRasterTri(const Frame& f, const int64_t* fx, const int64_t* fy, int tri,
                   const float* plane_s, std::vector<RasterTri>* out) {
  RasterTri rt;
  for (int k = 0; k < 3; ++k) {
    rt.x[k] = fx[k];
    rt.y[k] = fy[k];
  }
  const int64_t area2 =
      (rt.x[1] - rt.x[0]) * (rt.y[2] - rt.y[0]) - (rt.y[1] - rt.y[0]) * (rt.x[2] - rt.x[0]);
  if (area2 == 0) return;
  if (area2 < 0) {
    std::swap(rt.x[1], rt.x[2]);
    std::swap(rt.y[1], rt.y[2]);
  }
  const int64_t one = 1 << kSubpixelBits;
  const int64_t minx = std::min({rt.x[0], rt.x[1], rt.x[2]});
  const int64_t maxx = std::max({rt.x[0], rt.x[1], rt.x[2]});
  const int64_t miny = std::min({rt.y[0], rt.y[1], rt.y[2]});
  const int64_t maxy = std::max({rt.y[0], rt.y[1], rt.y[2]});
  // Ceil/floor division towards the sample lattice (coordinates may be negative).
  auto ceil_div = [&](int64_t a) { return a >= 0 ? (a + one - 1) / one : -((-a) / one); };
  auto floor_div = [&](int64_t a) { return a >= 0 ? a / one : -((-a + one - 1) / one); };
  rt.min_x = static_cast<int>(std::max<int64_t>(0, ceil_div(minx)));
  rt.min_y = static_cast<int>(std::max<int64_t>(0, ceil_div(miny)));
  rt.max_x = static_cast<int>(std::min<int64_t>(f.sw - 1, floor_div(maxx)));
  rt.max_y = static_cast<int>(std::min<int64_t>(f.sh - 1, floor_div(maxy)));
  if (rt.min_x > rt.max_x || rt.min_y > rt.max_y) return;  // covers no sample
  rt.za = plane_s[0];
  rt.zb = plane_s[1];
  rt.zc = plane_s[2];
  rt.tri = tri;
  out->push_back(rt);
}

// Planes (camera frame) of the near plane and the guard band, as n . p + w >= 0.
void ClipPlanes(const Frame& f, Eigen::Vector4d* planes) {
  const Camera& cam = *f.cam;
  const double umax = cam.width - 1 + f.guard_px, vmax = cam.height - 1 + f.guard_px;
  const double umin = -f.guard_px, vmin = -f.guard_px;
  planes[0] = {0, 0, 1, -cam.near_m};
  planes[1] = {cam.fx, 0, cam.cx - umin, 0};
  planes[2] = {-cam.fx, 0, umax - cam.cx, 0};
  planes[3] = {0, cam.fy, cam.cy - vmin, 0};
  planes[4] = {0, -cam.fy, vmax - cam.cy, 0};
}

// Sample-grid coordinates of a camera-frame point: sample (sx, sy) sits at pixel
// u = (sx + 0.5) / S - 0.5.
inline void ToSample(const Frame& f, const Eigen::Vector3d& p, double* sx, double* sy) {
  const Camera& cam = *f.cam;
  const double u = cam.fx * p.x() / p.z() + cam.cx;
  const double v = cam.fy * p.y() / p.z() + cam.cy;
  *sx = (u + 0.5) * f.S - 0.5;
  *sy = (v + 0.5) * f.S - 0.5;
}

}  // namespace

void ProjectVertices(const Frame& f, int begin, int end, ProjectedVertex* out) {
  Eigen::Vector4d planes[5];
  ClipPlanes(f, planes);
  for (int i = begin; i < end; ++i) {
    const Eigen::Vector3d p = f.cam_pos->col(i).cast<double>();
    ProjectedVertex& pv = out[i];
    pv.code = 0;
    for (int k = 0; k < 5; ++k) {
      if (planes[k].head<3>().dot(p) + planes[k][3] < 0) pv.code |= 1 << k;
    }
    if (pv.code == 0) {
      double sx, sy;
      ToSample(f, p, &sx, &sy);
      pv.x = std::llround(sx * kSubpixel);
      pv.y = std::llround(sy * kSubpixel);
    } else {
      pv.x = pv.y = 0;
    }
  }
}

void SetupTriangle(const Frame& f, int t, std::vector<RasterTri>* out) {
  const Camera& cam = *f.cam;
  TriAttr& attr = f.attrs[t];
  attr.valid = false;
  const int i0 = f.mesh->triangles(0, t), i1 = f.mesh->triangles(1, t),
            i2 = f.mesh->triangles(2, t);
  const ProjectedVertex& p0 = f.projected[i0];
  const ProjectedVertex& p1 = f.projected[i1];
  const ProjectedVertex& p2 = f.projected[i2];
  if (p0.code & p1.code & p2.code) return;  // entirely beyond one plane
  const int outside_any = p0.code | p1.code | p2.code;
  const Eigen::Vector3d v[3] = {f.cam_pos->col(i0).cast<double>(),
                                f.cam_pos->col(i1).cast<double>(),
                                f.cam_pos->col(i2).cast<double>()};
  const Eigen::Vector3d c[3] = {v[1].cross(v[2]), v[2].cross(v[0]), v[0].cross(v[1])};
  const double det = v[0].dot(c[0]);
  // det = n . V0 with n the outward normal: negative for front faces.
  if (det == 0 || (f.opt->cull_back_faces && det > 0)) return;

  for (int i = 0; i < 3; ++i) {
    attr.m[3 * i + 0] = static_cast<float>(c[i].x() / cam.fx);
    attr.m[3 * i + 1] = static_cast<float>(c[i].y() / cam.fy);
    attr.m[3 * i + 2] =
        static_cast<float>(c[i].z() - c[i].x() * cam.cx / cam.fx - c[i].y() * cam.cy / cam.fy);
  }
  double pa = 0, pb = 0, pc = 0;
  for (int i = 0; i < 3; ++i) {
    pa += c[i].x() / cam.fx;
    pb += c[i].y() / cam.fy;
    pc += c[i].z() - c[i].x() * cam.cx / cam.fx - c[i].y() * cam.cy / cam.fy;
  }
  pa /= det;
  pb /= det;
  pc /= det;
  attr.pa = static_cast<float>(pa);
  attr.pb = static_cast<float>(pb);
  attr.pc = static_cast<float>(pc);
  attr.valid = true;
  attr.v[0] = i0;
  attr.v[1] = i1;
  attr.v[2] = i2;
  const int region = f.mesh->triangle_region.empty() ? 0 : f.mesh->triangle_region[t];
  attr.label = static_cast<uint8_t>(region);
  for (int c = 0; c < 3; ++c) {
    attr.seg_rgb[c] = f.region_colors ? (*f.region_colors)[region][c] : 1.0f;
  }
  const double inv_s = 1.0 / f.S, off = 0.5 / f.S - 0.5;
  const float plane_s[3] = {static_cast<float>(pa * inv_s), static_cast<float>(pb * inv_s),
                            static_cast<float>(pc + (pa + pb) * off)};

  if (!outside_any) {
    const int64_t fx[3] = {p0.x, p1.x, p2.x}, fy[3] = {p0.y, p1.y, p2.y};
    EmitRasterTri(f, fx, fy, t, plane_s, out);
    return;
  }
  Eigen::Vector4d planes[5];
  ClipPlanes(f, planes);
  Eigen::Vector3d poly_a[9], poly_b[9];
  int n = 3;
  for (int k = 0; k < 3; ++k) poly_a[k] = v[k];
  Eigen::Vector3d* cur = poly_a;
  Eigen::Vector3d* nxt = poly_b;
  for (int p = 0; p < 5 && n >= 3; ++p) {
    if (!(outside_any & (1 << p))) continue;
    n = ClipPolygon(planes[p], cur, n, nxt);
    std::swap(cur, nxt);
  }
  if (n < 3) return;
  int64_t fx[9], fy[9];
  for (int k = 0; k < n; ++k) {
    double sx, sy;
    ToSample(f, cur[k], &sx, &sy);
    fx[k] = std::llround(sx * kSubpixel);
    fy[k] = std::llround(sy * kSubpixel);
  }
  for (int k = 1; k + 1 < n; ++k) {
    const int64_t tx[3] = {fx[0], fx[k], fx[k + 1]};
    const int64_t ty[3] = {fy[0], fy[k], fy[k + 1]};
    EmitRasterTri(f, tx, ty, t, plane_s, out);
  }
}

void RasterizeInto(const RasterTri& rt, int x0, int y0, int x1, int y1, int sw, float* zbuf,
                   int32_t* idbuf) {
  const int bx0 = std::max(rt.min_x, x0), bx1 = std::min(rt.max_x, x1 - 1);
  const int by0 = std::max(rt.min_y, y0), by1 = std::min(rt.max_y, y1 - 1);
  if (bx0 > bx1 || by0 > by1) return;
  const int64_t one = 1 << kSubpixelBits;
  int64_t dx[3], dy[3], row[3];
  const int64_t px = static_cast<int64_t>(bx0) * one, py = static_cast<int64_t>(by0) * one;
  for (int e = 0; e < 3; ++e) {
    const int a = e, b = (e + 1) % 3;
    dx[e] = rt.x[b] - rt.x[a];
    dy[e] = rt.y[b] - rt.y[a];
    const bool top_left = dy[e] < 0 || (dy[e] == 0 && dx[e] > 0);
    // Non top-left edges exclude samples exactly on them.
    row[e] = dx[e] * (py - rt.y[a]) - dy[e] * (px - rt.x[a]) - (top_left ? 0 : 1);
  }
  const int64_t step_x0 = dy[0] * one, step_x1 = dy[1] * one, step_x2 = dy[2] * one;
  const int64_t step_y0 = dx[0] * one, step_y1 = dx[1] * one, step_y2 = dx[2] * one;
  const int32_t tri = rt.tri;
  for (int sy = by0; sy <= by1; ++sy) {
    int64_t e0 = row[0], e1 = row[1], e2 = row[2];
    float* zrow = zbuf + static_cast<size_t>(sy) * sw;
    int32_t* irow = idbuf + static_cast<size_t>(sy) * sw;
    const float zrow_base = rt.zb * sy + rt.zc;
    for (int sx = bx0; sx <= bx1; ++sx) {
      if ((e0 | e1 | e2) >= 0) {
        const float iz = rt.za * sx + zrow_base;
        if (iz > zrow[sx]) {
          zrow[sx] = iz;
          irow[sx] = tri;
        }
      }
      e0 -= step_x0;
      e1 -= step_x1;
      e2 -= step_x2;
    }
    row[0] += step_y0;
    row[1] += step_y1;
    row[2] += step_y2;
  }
}

}  // namespace avatar::render::internal

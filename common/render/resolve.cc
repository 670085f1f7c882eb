// Resolve pass: turns the per-sample triangle ids into the per-pixel outputs (MSAA-style:
// each distinct triangle in a pixel is shaded once, weighted by its sample count), and
// projects landmarks with a visibility test against the rendered surface.
#include <algorithm>
#include <cmath>

#include "common/render/render_internal.h"

namespace avatar::render::internal {
namespace {

struct Shaded {
  float b[3];
  float uv[2];
  float n[3];
  float z;
  float rgb[3];
};

// Perspective-correct barycentrics at pixel (u, v), clamped onto the triangle (the
// triangle need not contain the pixel centre at silhouettes), then interpolated
// attributes and, if asked, the shaded colour.
inline void Shade(const Frame& f, const TriAttr& a, float u, float v, bool need_color,
                  Shaded* s) {
  float b0 = a.m[0] * u + a.m[1] * v + a.m[2];
  float b1 = a.m[3] * u + a.m[4] * v + a.m[5];
  float b2 = a.m[6] * u + a.m[7] * v + a.m[8];
  const float inv = 1.0f / (b0 + b1 + b2);
  b0 = std::max(0.0f, b0 * inv);
  b1 = std::max(0.0f, b1 * inv);
  b2 = std::max(0.0f, b2 * inv);
  const float sum = b0 + b1 + b2;
  if (sum > 0) {
    const float r = 1.0f / sum;
    b0 *= r;
    b1 *= r;
    b2 *= r;
  } else {
    b0 = b1 = b2 = 1.0f / 3;
  }
  s->b[0] = b0;
  s->b[1] = b1;
  s->b[2] = b2;
  const VertexAttr& p = f.verts[a.v[0]];
  const VertexAttr& q = f.verts[a.v[1]];
  const VertexAttr& r = f.verts[a.v[2]];
  s->uv[0] = b0 * p.u + b1 * q.u + b2 * r.u;
  s->uv[1] = b0 * p.v + b1 * q.v + b2 * r.v;
  s->z = b0 * p.z + b1 * q.z + b2 * r.z;
  float nx = b0 * p.nx + b1 * q.nx + b2 * r.nx;
  float ny = b0 * p.ny + b1 * q.ny + b2 * r.ny;
  float nz = b0 * p.nz + b1 * q.nz + b2 * r.nz;
  const float len2 = nx * nx + ny * ny + nz * nz;
  if (len2 > 0) {
    const float rl = 1.0f / std::sqrt(len2);
    nx *= rl;
    ny *= rl;
    nz *= rl;
  }
  s->n[0] = nx;
  s->n[1] = ny;
  s->n[2] = nz;
  if (!need_color) return;
  const RenderOptions& o = *f.opt;
  float albedo[3];
  if (f.texture != nullptr) {
    f.texture->Sample(s->uv[0], s->uv[1], albedo);
  } else {
    albedo[0] = o.untextured_albedo[0];
    albedo[1] = o.untextured_albedo[1];
    albedo[2] = o.untextured_albedo[2];
  }
  const float ndotl =
      std::max(0.0f, nx * o.light_dir_cam[0] + ny * o.light_dir_cam[1] + nz * o.light_dir_cam[2]);
  const float k = o.ambient + o.diffuse * ndotl;
  s->rgb[0] = albedo[0] * k;
  s->rgb[1] = albedo[1] * k;
  s->rgb[2] = albedo[2] * k;
}

// The triangle whose values the geometric outputs show at pixel centre (u, v): the nearest
// sampled triangle containing the centre; if none does (silhouettes), the one covering
// most samples unless background covers more (ties go to the surface, then the nearer).
inline int ChooseRepresentative(const Frame& f, const int* ids, const int* counts,
                                const float* near_iz, int n, int background, float u,
                                float v) {
  if (n == 0) return -1;
  // All samples on one triangle: it contains the centre (inside the samples' hull).
  if (n == 1 && background == 0) return ids[0];
  int best = -1;
  float best_iz = 0;
  for (int k = 0; k < n; ++k) {
    const TriAttr& a = f.attrs[ids[k]];
    float b[3];
    for (int i = 0; i < 3; ++i) b[i] = a.m[3 * i] * u + a.m[3 * i + 1] * v + a.m[3 * i + 2];
    const float sum = b[0] + b[1] + b[2];
    // Inside when every b_i / sum >= 0 (small slack for centres on an edge).
    const float eps = -1e-5f * std::abs(sum);
    const bool inside = sum > 0 ? (b[0] >= eps && b[1] >= eps && b[2] >= eps)
                                : (b[0] <= -eps && b[1] <= -eps && b[2] <= -eps);
    if (!inside) continue;
    const float iz = a.pa * u + a.pb * v + a.pc;
    if (best < 0 || iz > best_iz) {
      best = ids[k];
      best_iz = iz;
    }
  }
  if (best >= 0) return best;
  int rep = -1, rep_count = background;
  float rep_iz = 0;
  for (int k = 0; k < n; ++k) {
    if (counts[k] > rep_count || (counts[k] == rep_count && near_iz[k] > rep_iz)) {
      rep = ids[k];
      rep_count = counts[k];
      rep_iz = near_iz[k];
    }
  }
  return rep;
}

}  // namespace

namespace {

// S is a template parameter so the per-pixel sample loops unroll.
template <int S>
void ResolveTileT(const Frame& f, int px0, int py0, int px1, int py1, const float* zbuf,
                  const int32_t* idbuf, int32_t* rep_buf, RenderOutputs* out) {
  const RenderOptions& o = *f.opt;
  constexpr int ns = S * S;
  const float inv_ns = 1.0f / ns;
  const int W = f.cam->width;
  const bool want_color = o.output_color, want_seg = o.output_segmentation;
  const bool want_uv = o.output_uv, want_depth = o.output_depth;
  const bool want_normals = o.output_normals, want_ids = o.output_triangle_ids;
  const bool need_geometry = want_uv || want_depth || want_normals || want_ids;
  float* color = want_color ? out->color.data.data() : nullptr;
  float* coverage = want_color ? out->coverage.data.data() : nullptr;
  float* seg = want_seg ? out->segmentation.data.data() : nullptr;
  uint8_t* labels = want_seg ? out->labels.data.data() : nullptr;
  float* uv = want_uv ? out->uv.data.data() : nullptr;
  uint8_t* uv_mask = want_uv ? out->uv_mask.data.data() : nullptr;
  float* depth = want_depth ? out->depth.data.data() : nullptr;
  float* normals = want_normals ? out->normals.data.data() : nullptr;
  int32_t* tri_ids = want_ids ? out->triangle_id.data.data() : nullptr;
  float* bary = want_ids ? out->barycentrics.data.data() : nullptr;
  const float bg[3] = {o.background[0], o.background[1], o.background[2]};
  // The single-surface outputs of a pixel (never blended): UV, depth, normal, triangle id.
  auto write_surface = [&](size_t pix, const Shaded& sh, int32_t tri) {
    if (want_uv) {
      uv[pix * 2] = sh.uv[0];
      uv[pix * 2 + 1] = sh.uv[1];
      uv_mask[pix] = 1;
    }
    if (want_depth) depth[pix] = sh.z;
    if (want_normals) {
      normals[pix * 3] = sh.n[0];
      normals[pix * 3 + 1] = sh.n[1];
      normals[pix * 3 + 2] = sh.n[2];
    }
    if (want_ids) {
      tri_ids[pix] = tri;
      bary[pix * 3] = sh.b[0];
      bary[pix * 3 + 1] = sh.b[1];
      bary[pix * 3 + 2] = sh.b[2];
    }
  };

  for (int y = py0; y < py1; ++y) {
    for (int x = px0; x < px1; ++x) {
      // Distinct triangles among the pixel's samples, with counts and nearest 1/z.
      const size_t pix = static_cast<size_t>(y) * W + x;
      const float fu = static_cast<float>(x), fv = static_cast<float>(y);
      const int32_t* first = idbuf + static_cast<size_t>(y * S) * f.sw + x * S;
      const int32_t id0 = first[0];
      bool uniform = id0 >= 0;
      for (int j = 0; j < S && uniform; ++j) {
        for (int i = 0; i < S; ++i) uniform &= first[static_cast<size_t>(j) * f.sw + i] == id0;
      }
      if (uniform) {
        // Fast path: the whole pixel sees one triangle, which contains the pixel centre.
        const TriAttr& a = f.attrs[id0];
        Shaded s;
        Shade(f, a, fu, fv, want_color, &s);
        rep_buf[pix] = id0;
        if (want_color) {
          color[pix * 3] = s.rgb[0];
          color[pix * 3 + 1] = s.rgb[1];
          color[pix * 3 + 2] = s.rgb[2];
          coverage[pix] = 1;
        }
        if (want_seg) {
          seg[pix * 3] = a.seg_rgb[0];
          seg[pix * 3 + 1] = a.seg_rgb[1];
          seg[pix * 3 + 2] = a.seg_rgb[2];
          labels[pix] = a.label;
        }
        write_surface(pix, s, id0);
        continue;
      }
      int ids[16], counts[16];
      float near_iz[16];
      int n = 0, background = 0;
      for (int j = 0; j < S; ++j) {
        const size_t row = static_cast<size_t>(y * S + j) * f.sw + x * S;
        for (int i = 0; i < S; ++i) {
          const int id = idbuf[row + i];
          if (id < 0) {
            ++background;
            continue;
          }
          const float iz = zbuf[row + i];
          if (n > 0 && ids[n - 1] == id) {  // the common case: same as the last one
            ++counts[n - 1];
            near_iz[n - 1] = std::max(near_iz[n - 1], iz);
            continue;
          }
          int k = 0;
          while (k < n && ids[k] != id) ++k;
          if (k == n) {
            ids[n] = id;
            counts[n] = 0;
            near_iz[n] = iz;
            ++n;
          }
          ++counts[k];
          near_iz[k] = std::max(near_iz[k], iz);
        }
      }
      if (n == 0) {  // background only
        rep_buf[pix] = -1;
        if (want_color) {
          color[pix * 3] = bg[0];
          color[pix * 3 + 1] = bg[1];
          color[pix * 3 + 2] = bg[2];
          coverage[pix] = 0;
        }
        if (want_seg) {
          seg[pix * 3] = bg[0];
          seg[pix * 3 + 1] = bg[1];
          seg[pix * 3 + 2] = bg[2];
          labels[pix] = kBackgroundLabel;
        }
        if (want_uv) {
          uv[pix * 2] = uv[pix * 2 + 1] = 0;
          uv_mask[pix] = 0;
        }
        if (want_depth) depth[pix] = 0;
        if (want_normals) normals[pix * 3] = normals[pix * 3 + 1] = normals[pix * 3 + 2] = 0;
        if (want_ids) {
          tri_ids[pix] = -1;
          bary[pix * 3] = bary[pix * 3 + 1] = bary[pix * 3 + 2] = 0;
        }
        continue;
      }
      const int rep = ChooseRepresentative(f, ids, counts, near_iz, n, background, fu, fv);
      rep_buf[pix] = rep;
      Shaded rep_shade;
      bool rep_shaded = false;
      if (want_color) {
        float rgb[3] = {bg[0] * background, bg[1] * background, bg[2] * background};
        for (int k = 0; k < n; ++k) {
          Shaded s;
          Shade(f, f.attrs[ids[k]], fu, fv, true, &s);
          rgb[0] += counts[k] * s.rgb[0];
          rgb[1] += counts[k] * s.rgb[1];
          rgb[2] += counts[k] * s.rgb[2];
          if (ids[k] == rep) {
            rep_shade = s;
            rep_shaded = true;
          }
        }
        color[pix * 3] = rgb[0] * inv_ns;
        color[pix * 3 + 1] = rgb[1] * inv_ns;
        color[pix * 3 + 2] = rgb[2] * inv_ns;
        coverage[pix] = (ns - background) * inv_ns;
      }
      if (want_seg) {
        float rgb[3] = {bg[0] * background, bg[1] * background, bg[2] * background};
        for (int k = 0; k < n; ++k) {
          const float* rc = f.attrs[ids[k]].seg_rgb;
          rgb[0] += counts[k] * rc[0];
          rgb[1] += counts[k] * rc[1];
          rgb[2] += counts[k] * rc[2];
        }
        seg[pix * 3] = rgb[0] * inv_ns;
        seg[pix * 3 + 1] = rgb[1] * inv_ns;
        seg[pix * 3 + 2] = rgb[2] * inv_ns;
        labels[pix] = rep < 0 ? kBackgroundLabel : f.attrs[rep].label;
      }
      if (!need_geometry) continue;
      if (rep < 0) {
        if (want_uv) {
          uv[pix * 2] = uv[pix * 2 + 1] = 0;
          uv_mask[pix] = 0;
        }
        if (want_depth) depth[pix] = 0;
        if (want_normals) normals[pix * 3] = normals[pix * 3 + 1] = normals[pix * 3 + 2] = 0;
        if (want_ids) {
          tri_ids[pix] = -1;
          bary[pix * 3] = bary[pix * 3 + 1] = bary[pix * 3 + 2] = 0;
        }
        continue;
      }
      if (!rep_shaded) Shade(f, f.attrs[rep], fu, fv, false, &rep_shade);
      write_surface(pix, rep_shade, rep);
    }
  }
}

}  // namespace

void ResolveTile(const Frame& f, int px0, int py0, int px1, int py1, const float* zbuf,
                 const int32_t* idbuf, int32_t* rep_buf, RenderOutputs* out) {
  switch (f.S) {
    case 1:
      return ResolveTileT<1>(f, px0, py0, px1, py1, zbuf, idbuf, rep_buf, out);
    case 2:
      return ResolveTileT<2>(f, px0, py0, px1, py1, zbuf, idbuf, rep_buf, out);
    case 3:
      return ResolveTileT<3>(f, px0, py0, px1, py1, zbuf, idbuf, rep_buf, out);
    default:
      return ResolveTileT<4>(f, px0, py0, px1, py1, zbuf, idbuf, rep_buf, out);
  }
}

void ProjectLandmarks(const Frame& f, absl::Span<const SurfacePoint> landmarks,
                      const int32_t* rep_buf, std::vector<ProjectedLandmark>* out) {
  const Camera& cam = *f.cam;
  const Eigen::Matrix3f r = cam.cam_from_world.linear().cast<float>();
  const Eigen::Vector3f tr = cam.cam_from_world.translation().cast<float>();
  out->resize(landmarks.size());
  for (size_t i = 0; i < landmarks.size(); ++i) {
    const SurfacePoint& sp = landmarks[i];
    Eigen::Vector3f p_cam;
    if (sp.triangle >= 0) {
      p_cam.setZero();
      for (int k = 0; k < 3; ++k) {
        p_cam += sp.barycentric[k] * f.cam_pos->col(f.mesh->triangles(k, sp.triangle));
      }
    } else {
      p_cam = r * sp.position + tr;
    }
    ProjectedLandmark& lm = (*out)[i];
    lm = ProjectedLandmark();
    lm.depth = p_cam.z();
    lm.in_front = p_cam.z() >= cam.near_m;
    if (!lm.in_front) continue;
    const Eigen::Vector2d px = cam.ProjectCam(p_cam.cast<double>());
    lm.pixel = px.cast<float>();
    const long ix = std::lround(px.x()), iy = std::lround(px.y());
    if (ix < 0 || iy < 0 || ix >= cam.width || iy >= cam.height) continue;
    const int rep = rep_buf[static_cast<size_t>(iy) * cam.width + ix];
    if (rep < 0 || rep == sp.triangle) {
      lm.visible = true;
      continue;
    }
    if (sp.triangle >= 0) {
      // A triangle sharing a vertex with the landmark's is the same surface: near
      // silhouettes its depth along the ray can differ by more than any sane tolerance.
      const int32_t* a = f.attrs[rep].v;
      bool adjacent = false;
      for (int k = 0; k < 3; ++k) {
        const int v = f.mesh->triangles(k, sp.triangle);
        adjacent |= a[0] == v || a[1] == v || a[2] == v;
      }
      if (adjacent) {
        lm.visible = true;
        continue;
      }
    }
    // Depth of the surface seen at this pixel, along the landmark's own ray.
    const TriAttr& a = f.attrs[rep];
    const float iz = a.pa * lm.pixel.x() + a.pb * lm.pixel.y() + a.pc;
    const float tol = f.opt->landmark_depth_tolerance_abs +
                      f.opt->landmark_depth_tolerance_rel * lm.depth;
    lm.visible = iz <= 0 || lm.depth <= 1.0f / iz + tol;
  }
}

}  // namespace avatar::render::internal

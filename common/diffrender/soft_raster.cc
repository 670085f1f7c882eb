#include "common/diffrender/soft_raster.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "common/render/thread_pool.h"

namespace avatar::diffrender {
namespace {

using Vec2 = Eigen::Vector2d;

double Cross(const Vec2& a, const Vec2& b) { return a.x() * b.y() - a.y() * b.x(); }

// A front-facing triangle after projection.
struct Tri {
  Vec2 v[3];        // pixel coordinates
  double q[3];      // inverse camera depth 1/z per vertex (affine in screen space)
  int idx[3];       // vertex indices
  Eigen::Vector3d color;
  double orient;    // +1 or -1: sign of the screen-space signed area
  int x0, x1, y0, y1;  // expanded pixel bounding box, clipped to the image
};

// Signed distance and interpolated inverse depth of one pixel against one triangle.
struct PairGeom {
  double sd = 0;     // > 0 inside, pixels
  double q = 0;      // inverse depth at the pixel (at the nearest boundary point outside)
  int edge = 0;      // nearest edge: from v[edge] to v[(edge + 1) % 3]
  double t = 0;      // parameter of the nearest point on that edge, in [0, 1]
  double dist = 0;   // |sd|
  Vec2 n = Vec2::Zero();  // unit vector from the nearest boundary point to the pixel
  bool inside = false;
  double N[3] = {0, 0, 0};  // inside: sub-areas cross(v[i+1]-p, v[i+2]-p)
  double A2 = 0;            // inside: their sum
};

void EvalPair(const Tri& tri, const Vec2& p, PairGeom* g) {
  double best_d2 = std::numeric_limits<double>::infinity();
  bool inside = true;
  for (int k = 0; k < 3; ++k) {
    const Vec2& a = tri.v[k];
    const Vec2 e = tri.v[(k + 1) % 3] - a;
    const Vec2 r = p - a;
    if (Cross(e, r) * tri.orient < 0) inside = false;
    const double ee = e.squaredNorm();
    const double t = ee > 0 ? std::clamp(r.dot(e) / ee, 0.0, 1.0) : 0.0;
    const Vec2 c = a + t * e;
    const double d2 = (p - c).squaredNorm();
    if (d2 < best_d2) {
      best_d2 = d2;
      g->edge = k;
      g->t = t;
      g->n = p - c;
    }
  }
  g->dist = std::sqrt(best_d2);
  if (g->dist > 0) g->n /= g->dist;
  g->inside = inside;
  g->sd = inside ? g->dist : -g->dist;
  if (inside) {
    g->A2 = 0;
    double nq = 0;
    for (int i = 0; i < 3; ++i) {
      g->N[i] = Cross(tri.v[(i + 1) % 3] - p, tri.v[(i + 2) % 3] - p);
      g->A2 += g->N[i];
      nq += g->N[i] * tri.q[i];
    }
    g->q = nq / g->A2;
  } else {
    const int a = g->edge, b = (g->edge + 1) % 3;
    g->q = (1 - g->t) * tri.q[a] + g->t * tri.q[b];
  }
}

// Adds dLoss/d(screen vertices, inverse depths) of one pair given dLoss/dsd and dLoss/dq.
void PairBackward(const Tri& tri, const Vec2& p, const PairGeom& g, double dsd, double dq,
                  Eigen::Matrix3Xd* acc) {
  Vec2 gv[3] = {Vec2::Zero(), Vec2::Zero(), Vec2::Zero()};
  double gq[3] = {0, 0, 0};
  const int a = g.edge, b = (g.edge + 1) % 3;
  if (g.dist > 0) {
    // d|p - c|/dv by the envelope theorem (t is optimal or at a clamp).
    const double s = g.inside ? dsd : -dsd;
    gv[a] -= s * (1 - g.t) * g.n;
    gv[b] -= s * g.t * g.n;
  }
  if (g.inside) {
    // q = sum_i N_i q_i / A2 with N_i = cross(v[i+1] - p, v[i+2] - p):
    // dq/dv_j = sum_i (q_i - q) dN_i/dv_j / A2, dq/dq_i = N_i / A2.
    for (int i = 0; i < 3; ++i) {
      const int j1 = (i + 1) % 3, j2 = (i + 2) % 3;
      const Vec2 x = tri.v[j1] - p, y = tri.v[j2] - p;
      const double c = dq * (tri.q[i] - g.q) / g.A2;
      gv[j1] += c * Vec2(y.y(), -y.x());
      gv[j2] += c * Vec2(-x.y(), x.x());
      gq[i] += dq * g.N[i] / g.A2;
    }
  } else {
    gq[a] += dq * (1 - g.t);
    gq[b] += dq * g.t;
    if (g.t > 0 && g.t < 1) {
      const Vec2 e = tri.v[b] - tri.v[a], r = p - tri.v[a];
      const double ee = e.squaredNorm(), num = r.dot(e);
      const Vec2 dt_da = (-e - r) / ee + 2 * num * e / (ee * ee);
      const Vec2 dt_db = r / ee - 2 * num * e / (ee * ee);
      const double c = dq * (tri.q[b] - tri.q[a]);
      gv[a] += c * dt_da;
      gv[b] += c * dt_db;
    }
  }
  for (int i = 0; i < 3; ++i) {
    auto col = acc->col(tri.idx[i]);
    col.x() += gv[i].x();
    col.y() += gv[i].y();
    col.z() += gq[i];
  }
}

struct PairTerm {
  int tri;
  double D;   // sigmoid(sd / sigma)
  double Dp;  // coverage D' = (D - c) / (1 - c): reaches 0 at the culling margin
  double z;   // camera depth at the pixel (at the nearest boundary point outside)
  PairGeom g;  // kept from Forward for Backward
};

// Soft occlusion of f by j: 0 when j is less than offset nearer (same surface), 1 when it
// is nearer by offset + softness or more, linear in between.
inline double OcclusionRamp(double dz, double offset, double inv_softness) {
  return std::clamp((dz - offset) * inv_softness, 0.0, 1.0);
}

// Per-pixel compositing (see SoftRasterOptions): a_f = D'_f (1 - min(1, O_f)) with
// O_f = sum_j D'_j ramp(z_f - z_j); image = sum a_f c_f + (1 - sum a_f) bg, or
// sum a_f c_f / sum a_f when the weights exceed 1 (near vertices and occluding folds).
struct Composite {
  std::vector<double> occ, a;
  double sum_a = 0;
  Eigen::Vector3d color = Eigen::Vector3d::Zero();

  std::vector<int> order;  // terms sorted by depth, nearest first

  void Forward(const std::vector<PairTerm>& terms, const std::vector<Tri>& tris,
               const Eigen::Vector3d& bg, double offset, double inv_softness) {
    const size_t k = terms.size();
    occ.assign(k, 0.0);
    a.resize(k);
    order.resize(k);
    for (size_t i = 0; i < k; ++i) order[i] = static_cast<int>(i);
    std::sort(order.begin(), order.end(),
              [&](int l, int r) { return terms[l].z < terms[r].z; });
    // Only triangles nearer by more than `offset` occlude: walk the sorted list.
    for (size_t fi = 1; fi < k; ++fi) {
      const PairTerm& f = terms[order[fi]];
      double o = 0;
      for (size_t ji = 0; ji < fi; ++ji) {
        const PairTerm& j = terms[order[ji]];
        if (f.z - j.z <= offset) break;
        o += j.Dp * OcclusionRamp(f.z - j.z, offset, inv_softness);
      }
      occ[order[fi]] = o;
    }
    sum_a = 0;
    Eigen::Vector3d ca = Eigen::Vector3d::Zero();
    for (size_t f = 0; f < k; ++f) {
      a[f] = terms[f].Dp * (1 - std::min(1.0, occ[f]));
      sum_a += a[f];
      ca += a[f] * tris[terms[f].tri].color;
    }
    color = sum_a <= 1 ? Eigen::Vector3d(ca + (1 - sum_a) * bg) : Eigen::Vector3d(ca / sum_a);
  }
};

}  // namespace

absl::Status SoftRasterOptions::Validate() const {
  if (!(sigma_px > 1e-4 && sigma_px <= 50)) {
    return absl::InvalidArgumentError(
        absl::StrCat("SoftRasterOptions.sigma_px must be in (1e-4, 50], got ", sigma_px));
  }
  if (!(depth_softness_m > 0 && std::isfinite(depth_softness_m))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "SoftRasterOptions.depth_softness_m must be positive, got ", depth_softness_m));
  }
  if (!(occlusion_offset_m >= 0 && std::isfinite(occlusion_offset_m))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "SoftRasterOptions.occlusion_offset_m must be >= 0, got ", occlusion_offset_m));
  }
  if (!(min_coverage > 0 && min_coverage <= 0.1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("SoftRasterOptions.min_coverage must be in (0, 0.1], got ", min_coverage));
  }
  if (tile_size < 4 || tile_size > 256) {
    return absl::InvalidArgumentError(
        absl::StrCat("SoftRasterOptions.tile_size must be in [4, 256], got ", tile_size));
  }
  if (!background.allFinite()) {
    return absl::InvalidArgumentError("SoftRasterOptions.background must be finite");
  }
  return absl::OkStatus();
}

struct SoftRasterizer::State {
  std::unique_ptr<render::ThreadPool> pool;
  int pool_threads = -1;
  SoftRasterOptions options;
  render::Camera camera;
  int width = 0, height = 0, num_vertices = 0, tiles_x = 0, tiles_y = 0;
  bool has_forward = false;
  std::vector<Tri> tris;
  std::vector<std::vector<int>> tile_tris;
  // Per tile, per pixel of the tile: the pairs of the last Forward (reused by Backward).
  std::vector<std::vector<std::vector<PairTerm>>> tile_pix;
  Eigen::Matrix3Xd cam_points;  // the last Forward's vertices, for the projection Jacobian
  std::vector<Eigen::Matrix3Xd> accumulators;
  std::atomic<long long> pairs{0};

  void EnsurePool(int n) {
    if (n <= 0) n = std::max(1u, std::thread::hardware_concurrency());
    if (pool_threads != n) {
      pool = std::make_unique<render::ThreadPool>(n);
      pool_threads = n;
    }
  }

  // Fills pix[(y - y0) * ts + (x - x0)] with the pairs of every pixel of a tile, scanning
  // each binned triangle's bounding box inside the tile (cost ~ pairs, not pixels x list).
  void CollectTile(int tile, std::vector<std::vector<PairTerm>>* pix) const {
    const int ts = options.tile_size;
    pix->resize(static_cast<size_t>(ts) * ts);
    for (auto& v : *pix) v.clear();
    const int tx0 = (tile % tiles_x) * ts, ty0 = (tile / tiles_x) * ts;
    const int tx1 = std::min(width, tx0 + ts) - 1, ty1 = std::min(height, ty0 + ts) - 1;
    const double inv_sigma = 1.0 / options.sigma_px;
    const double c = options.min_coverage;
    PairGeom g;
    for (int ti : tile_tris[tile]) {
      const Tri& tri = tris[ti];
      for (int y = std::max(ty0, tri.y0); y <= std::min(ty1, tri.y1); ++y) {
        for (int x = std::max(tx0, tri.x0); x <= std::min(tx1, tri.x1); ++x) {
          EvalPair(tri, Vec2(x, y), &g);
          const double D = 1.0 / (1.0 + std::exp(-g.sd * inv_sigma));
          if (D <= c) continue;
          (*pix)[static_cast<size_t>(y - ty0) * ts + (x - tx0)].push_back(
              {ti, D, (D - c) / (1 - c), 1.0 / g.q, g});
        }
      }
    }
  }
};

SoftRasterizer::SoftRasterizer() : state_(std::make_unique<State>()) {}
SoftRasterizer::~SoftRasterizer() = default;

long long SoftRasterizer::last_pair_count() const { return state_->pairs.load(); }

absl::Status SoftRasterizer::Forward(const Eigen::Matrix3Xd& cam_points,
                                     const Eigen::Matrix3Xi& triangles,
                                     const Eigen::Matrix3Xf& triangle_colors,
                                     const render::Camera& camera,
                                     const SoftRasterOptions& options, render::ImageF* image) {
  State& s = *state_;
  s.has_forward = false;
  if (auto st = options.Validate(); !st.ok()) return st;
  if (auto st = camera.Validate(); !st.ok()) return st;
  if (triangle_colors.cols() != triangles.cols()) {
    return absl::InvalidArgumentError(absl::StrCat("soft raster: ", triangles.cols(),
                                                   " triangles but ", triangle_colors.cols(),
                                                   " triangle colours"));
  }
  if (!cam_points.allFinite()) {
    return absl::InvalidArgumentError("soft raster: vertex positions contain NaN or infinity");
  }
  const int V = static_cast<int>(cam_points.cols());
  if (triangles.size() > 0 && (triangles.minCoeff() < 0 || triangles.maxCoeff() >= V)) {
    return absl::InvalidArgumentError(
        absl::StrCat("soft raster: triangle indices must be in [0, ", V, ")"));
  }
  s.options = options;
  s.camera = camera;
  s.width = camera.width;
  s.height = camera.height;
  s.num_vertices = V;
  s.cam_points = cam_points;
  s.EnsurePool(options.num_threads);

  // Triangle setup: near-plane and back-face culling, projection, expanded bounding boxes.
  const double margin = options.sigma_px * std::log(1.0 / options.min_coverage - 1.0);
  s.tris.clear();
  for (int f = 0; f < triangles.cols(); ++f) {
    Tri t;
    Eigen::Vector3d c[3];
    bool near = false;
    for (int k = 0; k < 3; ++k) {
      t.idx[k] = triangles(k, f);
      c[k] = cam_points.col(t.idx[k]);
      if (c[k].z() < camera.near_m) near = true;
    }
    if (near) continue;
    // det = n . V0 with n the outward normal: negative for front faces (as common/render).
    const double det = c[0].dot(c[1].cross(c[2]));
    if (det == 0 || (options.cull_back_faces && det > 0)) continue;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d uvz = ProjectToScreen(camera, c[k]);
      t.v[k] = uvz.head<2>();
      t.q[k] = 1.0 / uvz.z();
    }
    const double area2 = Cross(t.v[1] - t.v[0], t.v[2] - t.v[0]);
    if (area2 == 0) continue;
    t.orient = area2 > 0 ? 1.0 : -1.0;
    const double minx = std::min({t.v[0].x(), t.v[1].x(), t.v[2].x()}) - margin;
    const double maxx = std::max({t.v[0].x(), t.v[1].x(), t.v[2].x()}) + margin;
    const double miny = std::min({t.v[0].y(), t.v[1].y(), t.v[2].y()}) - margin;
    const double maxy = std::max({t.v[0].y(), t.v[1].y(), t.v[2].y()}) + margin;
    if (maxx < 0 || maxy < 0 || minx > s.width - 1 || miny > s.height - 1) continue;
    t.x0 = std::max(0, static_cast<int>(std::ceil(minx)));
    t.x1 = std::min(s.width - 1, static_cast<int>(std::floor(maxx)));
    t.y0 = std::max(0, static_cast<int>(std::ceil(miny)));
    t.y1 = std::min(s.height - 1, static_cast<int>(std::floor(maxy)));
    if (t.x0 > t.x1 || t.y0 > t.y1) continue;
    t.color = triangle_colors.col(f).cast<double>();
    s.tris.push_back(t);
  }

  // Bin triangles into tiles.
  const int ts = options.tile_size;
  s.tiles_x = (s.width + ts - 1) / ts;
  s.tiles_y = (s.height + ts - 1) / ts;
  s.tile_tris.resize(static_cast<size_t>(s.tiles_x) * s.tiles_y);
  for (auto& l : s.tile_tris) l.clear();
  for (int i = 0; i < static_cast<int>(s.tris.size()); ++i) {
    const Tri& t = s.tris[i];
    for (int ty = t.y0 / ts; ty <= t.y1 / ts; ++ty) {
      for (int tx = t.x0 / ts; tx <= t.x1 / ts; ++tx) {
        s.tile_tris[static_cast<size_t>(ty) * s.tiles_x + tx].push_back(i);
      }
    }
  }

  image->Reset(s.width, s.height, 3);
  s.tile_pix.resize(s.tile_tris.size());
  s.pairs = 0;
  const Eigen::Vector3d bg = options.background.cast<double>();
  const double offset = options.occlusion_offset_m, inv_soft = 1.0 / options.depth_softness_m;
  s.pool->ParallelFor(static_cast<int>(s.tile_tris.size()), [&](int tile) {
    const int tx = tile % s.tiles_x, ty = tile / s.tiles_x;
    const std::vector<int>& list = s.tile_tris[tile];
    std::vector<std::vector<PairTerm>>& pix = s.tile_pix[tile];
    Composite comp;
    long long pairs = 0;
    if (!list.empty()) s.CollectTile(tile, &pix);
    for (int y = ty * ts; y < std::min(s.height, (ty + 1) * ts); ++y) {
      for (int x = tx * ts; x < std::min(s.width, (tx + 1) * ts); ++x) {
        float* out = image->at(x, y);
        if (list.empty()) {
          for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(bg[c]);
          continue;
        }
        const std::vector<PairTerm>& terms =
            pix[static_cast<size_t>(y - ty * ts) * ts + (x - tx * ts)];
        pairs += static_cast<long long>(terms.size());
        comp.Forward(terms, s.tris, bg, offset, inv_soft);
        const Eigen::Vector3d& col = comp.color;
        for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(col[c]);
      }
    }
    s.pairs += pairs;
  });
  s.has_forward = true;
  return absl::OkStatus();
}

absl::Status SoftRasterizer::Backward(const render::ImageF& d_image,
                                      Eigen::Matrix3Xd* d_cam_points,
                                      Eigen::Matrix3Xd* d_screen) {
  State& s = *state_;
  if (!s.has_forward) {
    return absl::FailedPreconditionError("soft raster: Backward needs a successful Forward");
  }
  if (d_image.width != s.width || d_image.height != s.height || d_image.channels != 3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "soft raster: dLoss/dImage must be ", s.width, "x", s.height, "x3, got ",
        d_image.width, "x", d_image.height, "x", d_image.channels));
  }
  const int chunks = s.pool->num_threads();
  s.accumulators.resize(chunks);
  for (auto& acc : s.accumulators) acc.setZero(3, s.num_vertices);
  const int ts = s.options.tile_size;
  const double inv_sigma = 1.0 / s.options.sigma_px;
  const double c = s.options.min_coverage;
  const double offset = s.options.occlusion_offset_m, inv_soft = 1.0 / s.options.depth_softness_m;
  const Eigen::Vector3d bg = s.options.background.cast<double>();
  std::atomic<int> next_tile{0};
  const int ntiles = static_cast<int>(s.tile_tris.size());
  s.pool->ParallelFor(chunks, [&](int chunk) {
    Eigen::Matrix3Xd* acc = &s.accumulators[chunk];
    std::vector<double> d_dp, d_z;
    Composite comp;
    for (int tile = next_tile++; tile < ntiles; tile = next_tile++) {
      const std::vector<int>& list = s.tile_tris[tile];
      if (list.empty()) continue;
      const int tx = tile % s.tiles_x, ty = tile / s.tiles_x;
      const std::vector<std::vector<PairTerm>>& pix = s.tile_pix[tile];
      for (int y = ty * ts; y < std::min(s.height, (ty + 1) * ts); ++y) {
        for (int x = tx * ts; x < std::min(s.width, (tx + 1) * ts); ++x) {
          const float* gi = d_image.at(x, y);
          if (gi[0] == 0 && gi[1] == 0 && gi[2] == 0) continue;
          const Eigen::Vector3d grad(gi[0], gi[1], gi[2]);
          const std::vector<PairTerm>& terms =
              pix[static_cast<size_t>(y - ty * ts) * ts + (x - tx * ts)];
          if (terms.empty()) continue;
          comp.Forward(terms, s.tris, bg, offset, inv_soft);
          const size_t k = terms.size();
          d_dp.assign(k, 0.0);
          d_z.assign(k, 0.0);
          const bool normalised = comp.sum_a > 1;
          for (size_t f = 0; f < k; ++f) {
            const Eigen::Vector3d& cf = s.tris[terms[f].tri].color;
            const double d_a = normalised ? grad.dot(cf - comp.color) / comp.sum_a
                                          : grad.dot(cf - bg);
            const double occ = comp.occ[f];
            d_dp[f] += d_a * (1 - std::min(1.0, occ));
            if (occ >= 1) continue;
            const double d_occ = -d_a * terms[f].Dp;
            for (size_t ji = 0; ji < k; ++ji) {
              const size_t j = comp.order[ji];
              const double dz = terms[f].z - terms[j].z;
              if (dz <= offset) break;  // sorted: the rest are not nearer by the offset
              d_dp[j] += d_occ * OcclusionRamp(dz, offset, inv_soft);
              const double r = (dz - offset) * inv_soft;
              if (r < 1) {
                const double t = d_occ * terms[j].Dp * inv_soft;
                d_z[f] += t;
                d_z[j] -= t;
              }
            }
          }
          const Vec2 p(x, y);
          for (size_t f = 0; f < k; ++f) {
            const PairTerm& t = terms[f];
            // D' = (D - c) / (1 - c), dD/dx = D (1 - D) with x = sd / sigma; z = 1 / q.
            const double d_sd = d_dp[f] * t.D * (1 - t.D) / (1 - c) * inv_sigma;
            const double d_q = -d_z[f] * t.z * t.z;
            if (d_sd == 0 && d_q == 0) continue;
            PairBackward(s.tris[t.tri], p, t.g, d_sd, d_q, acc);
          }
        }
      }
    }
  });
  Eigen::Matrix3Xd screen = s.accumulators[0];
  for (int c = 1; c < chunks; ++c) screen += s.accumulators[c];
  // (u, v, q) -> (u, v, z): dq/dz = -1 / z^2. Then u = fx x / z + cx, v = fy y / z + cy.
  d_cam_points->resize(3, s.num_vertices);
  const double fx = s.camera.fx, fy = s.camera.fy;
  for (int i = 0; i < s.num_vertices; ++i) {
    const Eigen::Vector3d X = s.cam_points.col(i);
    const double z = X.z();
    const double gu = screen(0, i), gv = screen(1, i);
    const double gz = -screen(2, i) / (z * z);
    screen(2, i) = gz;
    if (z <= 0) {
      d_cam_points->col(i).setZero();
      continue;
    }
    (*d_cam_points)(0, i) = gu * fx / z;
    (*d_cam_points)(1, i) = gv * fy / z;
    (*d_cam_points)(2, i) = gz - (gu * fx * X.x() + gv * fy * X.y()) / (z * z);
  }
  if (d_screen != nullptr) *d_screen = screen;
  return absl::OkStatus();
}

}  // namespace avatar::diffrender

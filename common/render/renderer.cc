#include "common/render/renderer.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "common/render/render_internal.h"
#include "common/render/thread_pool.h"

namespace avatar::render {

using internal::kMaxSampleGrid;
using internal::kTrianglesPerChunk;
using internal::RasterTri;

absl::Status RenderOptions::Validate() const {
  if (supersampling < 1 || supersampling > 4) {
    return absl::InvalidArgumentError(
        absl::StrFormat("supersampling must be in 1..4, got %d", supersampling));
  }
  if (tile_size < 8 || tile_size > 512) {
    return absl::InvalidArgumentError(
        absl::StrFormat("tile_size must be in 8..512, got %d", tile_size));
  }
  if (num_threads < 0 || num_threads > 256) {
    return absl::InvalidArgumentError(
        absl::StrFormat("num_threads must be in 0..256 (0 = all cores), got %d", num_threads));
  }
  if (!light_dir_cam.allFinite() || light_dir_cam.norm() < 1e-6f) {
    return absl::InvalidArgumentError("light_dir_cam must be a finite non-zero vector");
  }
  if (!(ambient >= 0) || !(diffuse >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("ambient and diffuse must be >= 0, got %g and %g", ambient, diffuse));
  }
  if (!(landmark_depth_tolerance_abs >= 0) || !(landmark_depth_tolerance_rel >= 0)) {
    return absl::InvalidArgumentError("landmark depth tolerances must be >= 0");
  }
  return absl::OkStatus();
}

struct Renderer::State {
  std::unique_ptr<ThreadPool> pool;
  int pool_threads = -1;
  Eigen::Matrix3Xf cam_pos;
  Eigen::Matrix3Xf cam_normals;
  std::vector<internal::VertexAttr> verts;
  std::vector<internal::ProjectedVertex> projected;
  std::vector<internal::TriAttr> attrs;
  std::vector<std::vector<internal::RasterTri>> chunks;
  std::vector<std::vector<const internal::RasterTri*>> bins;
  std::vector<float> zbuf;     // per sample: 1/z of the nearest surface, 0 = empty
  std::vector<int32_t> idbuf;  // per sample: triangle id, -1 = empty
  std::vector<int32_t> rep;    // per pixel: representative triangle, -1 = background
};

Renderer::Renderer() : state_(std::make_unique<State>()) {}
Renderer::~Renderer() = default;

absl::Status Renderer::Render(const RenderMesh& mesh, const Camera& camera,
                              const Texture* texture,
                              const std::vector<Eigen::Vector3f>* region_colors,
                              const RenderOptions& options,
                              absl::Span<const SurfacePoint> landmarks, RenderOutputs* out) {
  if (out == nullptr) return absl::InvalidArgumentError("Render: out must not be null");
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (absl::Status s = camera.Validate(); !s.ok()) return s;
  if (absl::Status s = mesh.Validate(); !s.ok()) return s;
  if (texture != nullptr) {
    if (absl::Status s = texture->Validate(); !s.ok()) return s;
  }
  const int S = options.supersampling;
  if (static_cast<int64_t>(camera.width) * S > kMaxSampleGrid ||
      static_cast<int64_t>(camera.height) * S > kMaxSampleGrid) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "image %dx%d with %dx supersampling exceeds the %d-sample grid limit", camera.width,
        camera.height, S, kMaxSampleGrid));
  }
  if (region_colors != nullptr) {
    const size_t num_regions = region_colors->size();
    for (size_t t = 0; t < mesh.triangle_region.size(); ++t) {
      if (mesh.triangle_region[t] >= num_regions) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "triangle %d has region %d but only %d region colours were given", t,
            mesh.triangle_region[t], num_regions));
      }
    }
    if (mesh.triangle_region.empty() && num_regions == 0) {
      return absl::InvalidArgumentError("region_colors is empty; need at least region 0");
    }
  }
  for (size_t i = 0; i < landmarks.size(); ++i) {
    const SurfacePoint& sp = landmarks[i];
    if (sp.triangle >= mesh.num_triangles()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "landmark %d is on triangle %d, mesh has %d triangles", i, sp.triangle,
          mesh.num_triangles()));
    }
  }

  State& st = *state_;
  const int want_threads = options.num_threads;
  if (!st.pool || st.pool_threads != want_threads) {
    st.pool = std::make_unique<ThreadPool>(want_threads);
    st.pool_threads = want_threads;
  }
  ThreadPool& pool = *st.pool;

  const int W = camera.width, H = camera.height;
  const int nv = mesh.num_vertices(), nt = mesh.num_triangles();
  internal::Frame f;
  f.mesh = &mesh;
  f.cam = &camera;
  f.texture = mesh.uvs.cols() > 0 ? texture : nullptr;
  f.region_colors = region_colors;
  f.opt = &options;
  f.cam_pos = &st.cam_pos;
  f.S = S;
  f.sw = W * S;
  f.sh = H * S;
  f.guard_px = std::max(W, H);

  // Vertices (and normals) into the camera frame.
  const Eigen::Matrix3f rot = camera.cam_from_world.linear().cast<float>();
  const Eigen::Vector3f trans = camera.cam_from_world.translation().cast<float>();
  st.cam_pos.resize(3, nv);
  st.cam_pos.noalias() = rot * mesh.positions;
  st.cam_pos.colwise() += trans;
  if (mesh.normals.cols() == nv && nv > 0) {
    st.cam_normals.resize(3, nv);
    st.cam_normals.noalias() = rot * mesh.normals;
  } else {
    // Normals are rotation-invariant in construction, so build them in the camera frame.
    st.cam_normals.setZero(3, nv);
    for (int t = 0; t < nt; ++t) {
      const int i0 = mesh.triangles(0, t), i1 = mesh.triangles(1, t),
                i2 = mesh.triangles(2, t);
      const Eigen::Vector3f n = (st.cam_pos.col(i1) - st.cam_pos.col(i0))
                                    .cross(st.cam_pos.col(i2) - st.cam_pos.col(i0));
      st.cam_normals.col(i0) += n;
      st.cam_normals.col(i1) += n;
      st.cam_normals.col(i2) += n;
    }
    for (int v = 0; v < nv; ++v) {
      const float len = st.cam_normals.col(v).norm();
      if (len > 0) st.cam_normals.col(v) /= len;
    }
  }

  st.verts.resize(nv);
  const bool has_uv = mesh.uvs.cols() > 0;
  for (int v = 0; v < nv; ++v) {
    internal::VertexAttr& a = st.verts[v];
    a.u = has_uv ? mesh.uvs(0, v) : 0.f;
    a.v = has_uv ? mesh.uvs(1, v) : 0.f;
    a.nx = st.cam_normals(0, v);
    a.ny = st.cam_normals(1, v);
    a.nz = st.cam_normals(2, v);
    a.z = st.cam_pos(2, v);
  }
  f.verts = st.verts.data();
  st.projected.resize(nv);
  internal::ProjectVertices(f, 0, nv, st.projected.data());
  f.projected = st.projected.data();

  // Triangle setup in fixed chunks (deterministic order whatever the thread count).
  st.attrs.resize(nt);
  f.attrs = st.attrs.data();
  const int num_chunks = (nt + kTrianglesPerChunk - 1) / kTrianglesPerChunk;
  if (static_cast<int>(st.chunks.size()) < num_chunks) st.chunks.resize(num_chunks);
  pool.ParallelFor(num_chunks, [&](int c) {
    std::vector<RasterTri>& tris = st.chunks[c];
    tris.clear();
    const int t1 = std::min(nt, (c + 1) * kTrianglesPerChunk);
    for (int t = c * kTrianglesPerChunk; t < t1; ++t) internal::SetupTriangle(f, t, &tris);
  });

  // Bin into tiles, in triangle order.
  const int tile = options.tile_size;
  const int tiles_x = (W + tile - 1) / tile, tiles_y = (H + tile - 1) / tile;
  const int num_tiles = tiles_x * tiles_y;
  st.bins.resize(num_tiles);
  for (auto& b : st.bins) b.clear();
  const int tile_s = tile * S;
  for (int c = 0; c < num_chunks; ++c) {
    for (const RasterTri& rt : st.chunks[c]) {
      const int tx0 = rt.min_x / tile_s, tx1 = rt.max_x / tile_s;
      const int ty0 = rt.min_y / tile_s, ty1 = rt.max_y / tile_s;
      for (int ty = ty0; ty <= ty1; ++ty) {
        for (int tx = tx0; tx <= tx1; ++tx) st.bins[ty * tiles_x + tx].push_back(&rt);
      }
    }
  }

  // Outputs and sample buffers (resized only when the size changes).
  const size_t ns = static_cast<size_t>(f.sw) * f.sh;
  st.zbuf.resize(ns);
  st.idbuf.resize(ns);
  st.rep.resize(static_cast<size_t>(W) * H);
  auto reset = [&](auto& img, bool on, int channels) {
    if (on) {
      img.width = W;
      img.height = H;
      img.channels = channels;
      img.data.resize(static_cast<size_t>(W) * H * channels);
    } else {
      img = std::decay_t<decltype(img)>();
    }
  };
  reset(out->color, options.output_color, 3);
  reset(out->coverage, options.output_color, 1);
  reset(out->segmentation, options.output_segmentation, 3);
  reset(out->labels, options.output_segmentation, 1);
  reset(out->uv, options.output_uv, 2);
  reset(out->uv_mask, options.output_uv, 1);
  reset(out->depth, options.output_depth, 1);
  reset(out->normals, options.output_normals, 3);
  reset(out->triangle_id, options.output_triangle_ids, 1);
  reset(out->barycentrics, options.output_triangle_ids, 3);

  pool.ParallelFor(num_tiles, [&](int ti) {
    const int tx = ti % tiles_x, ty = ti / tiles_x;
    const int px0 = tx * tile, py0 = ty * tile;
    const int px1 = std::min(W, px0 + tile), py1 = std::min(H, py0 + tile);
    const int sx0 = px0 * S, sy0 = py0 * S, sx1 = px1 * S, sy1 = py1 * S;
    for (int sy = sy0; sy < sy1; ++sy) {
      const size_t row = static_cast<size_t>(sy) * f.sw;
      std::fill(st.zbuf.begin() + row + sx0, st.zbuf.begin() + row + sx1, 0.0f);
      std::fill(st.idbuf.begin() + row + sx0, st.idbuf.begin() + row + sx1, -1);
    }
    for (const RasterTri* rt : st.bins[ti]) {
      internal::RasterizeInto(*rt, sx0, sy0, sx1, sy1, f.sw, st.zbuf.data(), st.idbuf.data());
    }
    internal::ResolveTile(f, px0, py0, px1, py1, st.zbuf.data(), st.idbuf.data(),
                          st.rep.data(), out);
  });

  internal::ProjectLandmarks(f, landmarks, st.rep.data(), &out->landmarks);
  return absl::OkStatus();
}

absl::StatusOr<RenderOutputs> Render(const RenderMesh& mesh, const Camera& camera,
                                     const Texture* texture,
                                     const std::vector<Eigen::Vector3f>* region_colors,
                                     const RenderOptions& options,
                                     absl::Span<const SurfacePoint> landmarks) {
  Renderer renderer;
  RenderOutputs out;
  if (absl::Status s = renderer.Render(mesh, camera, texture, region_colors, options,
                                       landmarks, &out);
      !s.ok()) {
    return s;
  }
  return out;
}

}  // namespace avatar::render

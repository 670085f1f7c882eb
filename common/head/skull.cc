// Closes the open MediaPipe face into a head. The added surface is a radial graph around the
// cranium centre C: rays from C through the face outline are swept along meridians (fixed
// azimuth about the Z axis, polar angle growing to the back pole at -Z). Along each ray the
// radius blends from the outline's own distance into the radius of a star-shaped solid, the
// union of convex pieces that all contain C (cranium, jaw, neck cylinder with a flat bottom),
// plus smooth ear bumps. A radial graph cannot self-intersect and closes at the pole, so the
// result is watertight by construction (the neck's bottom cap is part of the neck cylinder).
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Geometry>

#include "absl/strings/str_cat.h"
#include "common/head/face_topology.h"
#include "common/head/template_head.h"

namespace avatar::head {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Fraction of the way to the pole over which the radius blends from the outline into the
// solid: short enough to reach the skull shape quickly, long enough to avoid a crease.
constexpr double kBlendFraction = 0.30;

double SmoothStep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}

// Exit distance along unit ray d from point o (inside) of the ellipsoid centre e, radii r.
double EllipsoidExit(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& e,
                     const Eigen::Vector3d& r) {
  const Eigen::Vector3d p = (o - e).cwiseQuotient(r);
  const Eigen::Vector3d q = d.cwiseQuotient(r);
  const double a = q.squaredNorm(), b = 2.0 * p.dot(q), c = p.squaredNorm() - 1.0;
  const double disc = std::max(0.0, b * b - 4.0 * a * c);
  return (-b + std::sqrt(disc)) / (2.0 * a);
}

class SkullShape {
 public:
  explicit SkullShape(const SkullOptions& o) : o_(o) {
    centre_ = Eigen::Vector3d(0.0, o.cranium_centre_y_m, o.cranium_centre_z_m);
    for (int side = 0; side < 2; ++side) {
      const double x = side == 0 ? 0.079 : -0.079;
      ear_dir_[side] = (Eigen::Vector3d(x, 0.010, -0.035) - centre_).normalized();
    }
  }
  const Eigen::Vector3d& centre() const { return centre_; }

  // Distance from the centre to the surface along unit direction d.
  double Radius(const Eigen::Vector3d& d) const {
    const double cz = d.z() >= 0.0 ? o_.cranium_front_m : o_.cranium_back_m;
    const double cranium = EllipsoidExit(
        centre_, d, centre_,
        Eigen::Vector3d(o_.cranium_half_width_m, o_.cranium_half_height_m, cz));
    const double jaw = EllipsoidExit(
        centre_, d, Eigen::Vector3d(0.0, o_.jaw_centre_y_m, o_.jaw_centre_z_m),
        Eigen::Vector3d(o_.jaw_half_width_m, o_.jaw_half_height_m, o_.jaw_half_depth_m));
    double r = std::max({cranium, jaw, NeckExit(d)});
    for (int side = 0; side < 2; ++side) {
      const Eigen::Vector3d delta = d - ear_dir_[side];
      const double dv = delta.y(), dh = std::hypot(delta.x(), delta.z());
      r += o_.ear_height_m * std::exp(-(dv * dv) / (0.20 * 0.20) - (dh * dh) / (0.09 * 0.09));
    }
    return r;
  }

 private:
  double NeckExit(const Eigen::Vector3d& d) const {
    const double top_y = centre_.y() + 0.01;
    const double oz = centre_.z() - o_.neck_axis_z_m;
    double t = 1e9;
    const double a = d.x() * d.x() + d.z() * d.z();
    if (a > 1e-12) {
      const double b = 2.0 * oz * d.z(), c = oz * oz - o_.neck_radius_m * o_.neck_radius_m;
      t = (-b + std::sqrt(std::max(0.0, b * b - 4.0 * a * c))) / (2.0 * a);
    }
    if (d.y() < -1e-12) t = std::min(t, (o_.neck_bottom_y_m - centre_.y()) / d.y());
    if (d.y() > 1e-12) t = std::min(t, (top_y - centre_.y()) / d.y());
    return t;
  }

  SkullOptions o_;
  Eigen::Vector3d centre_;
  Eigen::Vector3d ear_dir_[2];
};

Eigen::Vector3d FromSpherical(double polar, double azimuth) {
  return Eigen::Vector3d(std::sin(polar) * std::cos(azimuth), std::sin(polar) * std::sin(azimuth),
                         std::cos(polar));
}

}  // namespace

absl::Status CloseHead(const SkullOptions& skull, HeadMesh* mesh) {
  if (mesh->num_vertices() != topo::kNumCanonicalVertices) {
    return absl::InvalidArgumentError(
        absl::StrCat("CloseHead expects the bare canonical face (", topo::kNumCanonicalVertices,
                     " vertices), got ", mesh->num_vertices()));
  }
  const SkullShape shape(skull);
  const Eigen::Vector3d C = shape.centre();
  const int n_oval = static_cast<int>(topo::kFaceOval.size()) - 1;  // closed loop, 36
  const int sub = skull.ring_subdivision + 1;                        // samples per segment
  const int m = n_oval * sub;                                        // samples per ring
  const int rings = skull.rings;

  // The face triangles traverse the oval in its listed order iff they contain a->b; the
  // skull triangles must then run b->a.
  bool face_runs_forward = false;
  const int a0 = topo::kFaceOval[0], b0 = topo::kFaceOval[1];
  for (int t = 0; t < mesh->num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) {
      if (mesh->triangles(k, t) == a0 && mesh->triangles((k + 1) % 3, t) == b0) {
        face_runs_forward = true;
      }
    }
  }

  // Ring-0 samples on the outline (fractions along each segment) and their spherical coords.
  std::vector<Eigen::Vector3d> base(m);
  std::vector<double> polar0(m), azimuth(m), radius0(m);
  for (int i = 0; i < n_oval; ++i) {
    const Eigen::Vector3d a = mesh->positions.col(topo::kFaceOval[i]).cast<double>();
    const Eigen::Vector3d b = mesh->positions.col(topo::kFaceOval[i + 1]).cast<double>();
    for (int f = 0; f < sub; ++f) {
      const int j = i * sub + f;
      base[j] = a + (b - a) * (static_cast<double>(f) / sub);
      const Eigen::Vector3d d = base[j] - C;
      radius0[j] = d.norm();
      polar0[j] = std::acos(std::clamp(d.z() / radius0[j], -1.0, 1.0));
      azimuth[j] = std::atan2(d.y(), d.x());
    }
  }
  const double max_from_pole = kPi - *std::min_element(polar0.begin(), polar0.end());

  std::vector<Eigen::Vector3f> pos;
  std::vector<Eigen::Vector2f> uv;
  const int first = mesh->num_vertices();
  auto add_vertex = [&](const Eigen::Vector3d& p, double polar, double az) {
    pos.push_back(p.cast<float>());
    const double rho = (kPi - polar) / max_from_pole;
    uv.emplace_back(static_cast<float>(kScalpUvCentreU + kScalpUvRadius * rho * std::cos(az)),
                    static_cast<float>(kScalpUvCentreV - kScalpUvRadius * rho * std::sin(az)));
    return first + static_cast<int>(pos.size()) - 1;
  };

  // Seam duplicates of the outline vertices (same position, scalp UVs).
  std::vector<int> ring0(n_oval);
  for (int i = 0; i < n_oval; ++i) {
    ring0[i] = add_vertex(base[i * sub], polar0[i * sub], azimuth[i * sub]);
  }
  std::vector<std::vector<int>> ring(rings, std::vector<int>(m));
  for (int k = 0; k < rings; ++k) {
    const double t = static_cast<double>(k + 1) / (rings + 1);
    const double s = SmoothStep(t / kBlendFraction);
    for (int j = 0; j < m; ++j) {
      const double polar = polar0[j] + (kPi - polar0[j]) * t;
      const Eigen::Vector3d d = FromSpherical(polar, azimuth[j]);
      const double r = (1.0 - s) * radius0[j] + s * shape.Radius(d);
      ring[k][j] = add_vertex(C + r * d, polar, azimuth[j]);
    }
  }
  const Eigen::Vector3d back(0.0, 0.0, -1.0);
  const int pole = add_vertex(C + shape.Radius(back) * back, kPi, 0.0);

  std::vector<Eigen::Vector3i> tris;
  // Emits a triangle whose winding follows the outline order (a->b along the loop, c further
  // back), flipped when the face already uses that direction.
  auto tri = [&](int a, int b, int c) {
    if (face_runs_forward) tris.emplace_back(b, a, c);
    else tris.emplace_back(a, b, c);
  };
  // Outline -> ring 0: segment (a, b) meets ring samples r_0..r_sub; a fans over the first
  // `half` gaps, b over the rest, and triangle (a, b, r_half) closes the strip.
  const int half = (sub + 1) / 2;
  for (int i = 0; i < n_oval; ++i) {
    const int a = ring0[i], b = ring0[(i + 1) % n_oval];
    for (int f = 0; f < sub; ++f) {
      const int r0 = ring[0][i * sub + f], r1 = ring[0][(i * sub + f + 1) % m];
      tri(f < half ? a : b, r1, r0);
    }
    tri(a, b, ring[0][(i * sub + half) % m]);
  }
  for (int k = 0; k + 1 < rings; ++k) {
    for (int j = 0; j < m; ++j) {
      const int j1 = (j + 1) % m;
      tri(ring[k][j], ring[k][j1], ring[k + 1][j]);
      tri(ring[k][j1], ring[k + 1][j1], ring[k + 1][j]);
    }
  }
  for (int j = 0; j < m; ++j) tri(ring[rings - 1][j], ring[rings - 1][(j + 1) % m], pole);

  // Append.
  const int total = first + static_cast<int>(pos.size());
  Eigen::Matrix3Xf P(3, total);
  Eigen::Matrix2Xf U(2, total);
  P.leftCols(first) = mesh->positions;
  U.leftCols(first) = mesh->uvs;
  for (size_t i = 0; i < pos.size(); ++i) {
    P.col(first + i) = pos[i];
    U.col(first + i) = uv[i];
  }
  Eigen::Matrix3Xi T(3, mesh->num_triangles() + static_cast<int>(tris.size()));
  T.leftCols(mesh->num_triangles()) = mesh->triangles;
  for (size_t i = 0; i < tris.size(); ++i) T.col(mesh->num_triangles() + i) = tris[i];
  mesh->positions = std::move(P);
  mesh->uvs = std::move(U);
  mesh->triangles = std::move(T);
  mesh->weld.resize(total);
  for (int v = 0; v < total; ++v) mesh->weld[v] = v;
  for (int i = 0; i < n_oval; ++i) mesh->weld[ring0[i]] = topo::kFaceOval[i];
  return absl::OkStatus();
}

}  // namespace avatar::head

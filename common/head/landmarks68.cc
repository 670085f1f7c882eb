#include "common/head/landmarks68.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

#include "absl/strings/str_cat.h"
#include "common/head/face_topology.h"

namespace avatar::head {
namespace {

SurfacePoint V(int a) { return SurfacePoint{{a, a, a}, {1.f, 0.f, 0.f}}; }
SurfacePoint E(int a, float wa, int b) { return SurfacePoint{{a, b, a}, {wa, 1.f - wa, 0.f}}; }

std::array<SurfacePoint, kNumLandmarks68> MakeTable() {
  return {{
      // Jaw 0-16 (equal arc length along the outline, see header).
      V(127), E(234, .70f, 93), E(93, .44f, 132), E(132, .29f, 58), E(58, .16f, 172),
      E(136, .95f, 150), E(150, .57f, 149), E(176, .81f, 148), V(152), E(400, .81f, 377),
      E(379, .57f, 378), E(365, .95f, 379), E(288, .16f, 397), E(361, .29f, 288),
      E(323, .44f, 361), E(454, .70f, 323), V(356),
      // Brows 17-26.
      E(70, .5f, 156), E(63, .5f, 53), E(105, .5f, 52), E(66, .5f, 65), E(107, .5f, 55),
      E(336, .5f, 285), E(296, .5f, 295), E(334, .5f, 282), E(293, .5f, 283), E(300, .5f, 383),
      // Nose 27-35.
      V(168), E(6, .4f, 197), E(195, .61f, 5), V(4), V(98), V(97), V(2), V(326), V(327),
      // Right eye 36-41.
      V(33), E(161, .33f, 160), E(158, .67f, 157), V(133), E(153, .67f, 154), E(163, .33f, 144),
      // Left eye 42-47.
      V(362), E(385, .67f, 384), E(388, .33f, 387), V(263), E(390, .33f, 373), E(380, .67f, 381),
      // Outer lips 48-59.
      V(61), E(39, .7f, 40), V(37), V(0), V(267), E(269, .7f, 270), V(291), E(321, .5f, 405),
      V(314), V(17), V(84), E(91, .5f, 181),
      // Inner lips 60-67.
      V(78), E(82, .6f, 81), V(13), E(312, .6f, 311), V(308), E(317, .6f, 402), V(14),
      E(87, .6f, 178),
  }};
}

std::array<int, kNumLandmarks68> MakeMirror() {
  std::array<int, kNumLandmarks68> m{};
  for (int i = 0; i <= 16; ++i) m[i] = 16 - i;
  for (int i = 17; i <= 26; ++i) m[i] = 43 - i;
  for (int i = 27; i <= 30; ++i) m[i] = i;
  for (int i = 31; i <= 35; ++i) m[i] = 66 - i;
  const int eyes[6][2] = {{36, 45}, {37, 44}, {38, 43}, {39, 42}, {40, 47}, {41, 46}};
  for (const auto& p : eyes) { m[p[0]] = p[1]; m[p[1]] = p[0]; }
  for (int i = 48; i <= 54; ++i) m[i] = 102 - i;
  for (int i = 55; i <= 59; ++i) m[i] = 114 - i;
  for (int i = 60; i <= 64; ++i) m[i] = 124 - i;
  m[65] = 67; m[66] = 66; m[67] = 65;
  return m;
}

absl::Status CheckPositions(const Eigen::Matrix3Xf& positions) {
  if (positions.cols() < topo::kNumCanonicalVertices) {
    return absl::InvalidArgumentError(absl::StrCat(
        "mesh has ", positions.cols(), " vertices; the 68 landmarks need the ",
        topo::kNumCanonicalVertices, " MediaPipe canonical vertices first"));
  }
  return absl::OkStatus();
}

}  // namespace

const std::array<SurfacePoint, kNumLandmarks68>& FrontalLandmarks68() {
  static const auto* table = new std::array<SurfacePoint, kNumLandmarks68>(MakeTable());
  return *table;
}

const std::array<int, kNumLandmarks68>& MirroredLandmark68() {
  static const auto* table = new std::array<int, kNumLandmarks68>(MakeMirror());
  return *table;
}

Eigen::Vector3d EvalSurfacePoint(const Eigen::Matrix3Xf& positions, const SurfacePoint& p) {
  Eigen::Vector3d out = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) {
    if (p.weight[k] != 0.f) out += p.weight[k] * positions.col(p.vertex[k]).cast<double>();
  }
  return out;
}

absl::StatusOr<std::array<Eigen::Vector3d, kNumLandmarks68>> Markers68(
    const Eigen::Matrix3Xf& positions) {
  if (auto s = CheckPositions(positions); !s.ok()) return s;
  std::array<Eigen::Vector3d, kNumLandmarks68> out;
  const auto& table = FrontalLandmarks68();
  for (int i = 0; i < kNumLandmarks68; ++i) out[i] = EvalSurfacePoint(positions, table[i]);
  return out;
}

absl::StatusOr<std::array<Eigen::Vector3d, kNumLandmarks68>> TemplateMarkers68(
    const HeadMesh& mesh) {
  return Markers68(mesh.positions);
}

absl::StatusOr<std::array<Eigen::Vector2d, kNumLandmarks68>> TemplateFrontal2D(
    const HeadMesh& mesh) {
  auto m3 = TemplateMarkers68(mesh);
  if (!m3.ok()) return m3.status();
  std::array<Eigen::Vector2d, kNumLandmarks68> out;
  for (int i = 0; i < kNumLandmarks68; ++i) out[i] = (*m3)[i].head<2>();
  return out;
}

absl::StatusOr<JawContourRows> BuildJawContourRows(const HeadMesh& mesh) {
  if (auto s = CheckPositions(mesh.positions); !s.ok()) return s;
  // Row half-width around each ray, and the fraction of the ray (from the centre) a
  // candidate must lie beyond: the silhouette of a face never reaches the inner half.
  constexpr double kRowHalfWidthM = 0.007;
  constexpr double kMinAlongFraction = 0.45;
  JawContourRows rows;
  rows.centre_head = 0.5 * (mesh.positions.col(topo::kSubnasale).cast<double>() +
                            mesh.positions.col(topo::kUpperLipInner).cast<double>());
  const auto& table = FrontalLandmarks68();
  for (int k = 0; k < 17; ++k) {
    const Eigen::Vector3d b = EvalSurfacePoint(mesh.positions, table[k]);
    Eigen::Vector3d out(b.x() - rows.centre_head.x(), b.y() - rows.centre_head.y(), 0.0);
    const double reach = out.norm();
    out /= reach;
    rows.outward_head[k] = out;
    std::vector<int>& row = rows.rows[k];
    for (int v = 0; v < topo::kNumCanonicalVertices; ++v) {
      if (!mesh.vertex_part.empty() && mesh.vertex_part[v] != Part::kFace) continue;
      const Eigen::Vector3d q = mesh.positions.col(v).cast<double>() - rows.centre_head;
      const Eigen::Vector2d q2(q.x(), q.y());
      const double along = q2.dot(out.head<2>());
      const double perp = (q2 - along * out.head<2>()).norm();
      if (along >= kMinAlongFraction * reach && perp <= kRowHalfWidthM) row.push_back(v);
    }
    // The frontal definition's main vertex always belongs to its row.
    const SurfacePoint& p = table[k];
    const int main = p.weight[0] >= p.weight[1] ? p.vertex[0] : p.vertex[1];
    if (std::find(row.begin(), row.end(), main) == row.end()) row.push_back(main);
  }
  return rows;
}

std::array<SurfacePoint, 17> PickJawContour(const JawContourRows& rows,
                                            const Eigen::Matrix3Xf& positions,
                                            const ProjectFn& project) {
  constexpr double kDirStepM = 0.01;
  std::array<SurfacePoint, 17> out;
  const Eigen::Vector2d c = project(rows.centre_head);
  for (int k = 0; k < 17; ++k) {
    Eigen::Vector2d dir = project(rows.centre_head + kDirStepM * rows.outward_head[k]) - c;
    const double n = dir.norm();
    // Row seen end-on (e.g. at 90° yaw): any direction is as good; keep the frontal pick.
    if (n < 1e-9) {
      out[k] = FrontalLandmarks68()[k];
      continue;
    }
    dir /= n;
    double best = -std::numeric_limits<double>::infinity();
    int best_v = rows.rows[k].front();
    for (int v : rows.rows[k]) {
      const double s = (project(positions.col(v).cast<double>()) - c).dot(dir);
      if (s > best) { best = s; best_v = v; }
    }
    out[k] = SurfacePoint{{best_v, best_v, best_v}, {1.f, 0.f, 0.f}};
  }
  return out;
}

absl::StatusOr<std::array<Eigen::Vector3d, kNumLandmarks68>> PosedMarkers68(
    const HeadMesh& mesh, const Eigen::Matrix3Xf& positions,
    const Eigen::Matrix3d& cam_from_head_rotation) {
  if (positions.cols() != mesh.positions.cols()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "positions have ", positions.cols(), " vertices, mesh has ", mesh.positions.cols()));
  }
  auto rows = BuildJawContourRows(mesh);
  if (!rows.ok()) return rows.status();
  auto markers = Markers68(positions);
  if (!markers.ok()) return markers.status();
  const ProjectFn ortho = [&](const Eigen::Vector3d& p) -> Eigen::Vector2d {
    return (cam_from_head_rotation * p).head<2>();
  };
  const auto jaw = PickJawContour(*rows, positions, ortho);
  for (int k = 0; k < 17; ++k) (*markers)[k] = EvalSurfacePoint(positions, jaw[k]);
  return markers;
}

}  // namespace avatar::head

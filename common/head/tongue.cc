// A closed tongue: a flattened ellipsoid inside the mouth, its tip just behind the inner lips
// so it is hidden at rest and shows when tongueOut pushes it forward.
#include <cmath>
#include <vector>

#include "common/head/face_topology.h"
#include "common/head/template_head.h"

namespace avatar::head {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr int kStacks = 8;   // latitude bands (pole to pole along Z)
constexpr int kSlices = 16;  // around the Z axis
constexpr float kHalfWidthM = 0.020f;
constexpr float kHalfThicknessM = 0.006f;
constexpr float kHalfLengthM = 0.028f;
constexpr float kTipBehindLipsM = 0.008f;  // tip this far behind the inner-lip mid-point
}  // namespace

absl::Status AddTongue(HeadMesh* mesh) {
  const Eigen::Vector3f upper = mesh->positions.col(topo::kUpperLipInner);
  const Eigen::Vector3f lower = mesh->positions.col(topo::kLowerLipInner);
  const Eigen::Vector3f mouth = 0.5f * (upper + lower);
  const Eigen::Vector3f centre(0.f, mouth.y() - 0.002f, mouth.z() - kTipBehindLipsM - kHalfLengthM);
  // Long axis along Z: poles at the tip (+Z) and the root (-Z).
  std::vector<Eigen::Vector3f> pos;
  pos.emplace_back(centre + Eigen::Vector3f(0, 0, kHalfLengthM));
  for (int s = 1; s < kStacks; ++s) {
    const double theta = kPi * s / kStacks;
    for (int k = 0; k < kSlices; ++k) {
      const double phi = 2 * kPi * k / kSlices;
      pos.emplace_back(centre + Eigen::Vector3f(
                                    static_cast<float>(kHalfWidthM * std::sin(theta) * std::cos(phi)),
                                    static_cast<float>(kHalfThicknessM * std::sin(theta) * std::sin(phi)),
                                    static_cast<float>(kHalfLengthM * std::cos(theta))));
    }
  }
  pos.emplace_back(centre - Eigen::Vector3f(0, 0, kHalfLengthM));
  const int base = mesh->num_vertices();
  const int n = static_cast<int>(pos.size());
  auto ring = [&](int s, int k) { return base + 1 + (s - 1) * kSlices + (k % kSlices); };
  std::vector<Eigen::Vector3i> tris;
  // Outward winding: the ring order (phi increasing) is counter-clockwise seen from +Z.
  for (int k = 0; k < kSlices; ++k) tris.emplace_back(base, ring(1, k), ring(1, k + 1));
  for (int s = 1; s + 1 < kStacks; ++s) {
    for (int k = 0; k < kSlices; ++k) {
      tris.emplace_back(ring(s, k), ring(s + 1, k), ring(s + 1, k + 1));
      tris.emplace_back(ring(s, k), ring(s + 1, k + 1), ring(s, k + 1));
    }
  }
  const int last = base + n - 1;
  for (int k = 0; k < kSlices; ++k) tris.emplace_back(last, ring(kStacks - 1, k + 1), ring(kStacks - 1, k));

  Eigen::Matrix3Xf P(3, base + n);
  Eigen::Matrix2Xf U(2, base + n);
  P.leftCols(base) = mesh->positions;
  U.leftCols(base) = mesh->uvs;
  for (int i = 0; i < n; ++i) {
    P.col(base + i) = pos[i];
    // Top-down projection (x -> u, z -> v): no seam; top and bottom share texels.
    const float fu = 0.5f + 0.5f * (pos[i].x() - centre.x()) / kHalfWidthM;
    const float fv = 0.5f - 0.5f * (pos[i].z() - centre.z()) / kHalfLengthM;
    U.col(base + i) << kTongueUvMinU + fu * (kTongueUvMaxU - kTongueUvMinU),
        kTongueUvMinV + fv * (kTongueUvMaxV - kTongueUvMinV);
  }
  const int t0 = mesh->num_triangles();
  Eigen::Matrix3Xi T(3, t0 + static_cast<int>(tris.size()));
  T.leftCols(t0) = mesh->triangles;
  for (size_t i = 0; i < tris.size(); ++i) T.col(t0 + i) = tris[i];
  mesh->positions = std::move(P);
  mesh->uvs = std::move(U);
  mesh->triangles = std::move(T);
  mesh->tongue_triangle_begin = t0;
  for (int i = 0; i < n; ++i) mesh->weld.push_back(base + i);
  return absl::OkStatus();
}

}  // namespace avatar::head

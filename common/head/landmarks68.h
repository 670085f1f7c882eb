// The 68 iBUG/dlib landmarks on the template head: each a fixed point on the MediaPipe face
// surface (a convex combination of the vertices of one mesh edge or vertex), plus the
// pose-dependent jaw line ("sliding contour") that follows the silhouette when the head turns.
//
// Index layout (0-based, as dlib's shape_predictor_68_face_landmarks): 0-16 jaw line from the
// subject's right ear (image left in a frontal photo) over the chin (8) to the left ear;
// 17-21 right brow (outer to inner), 22-26 left brow (inner to outer); 27-30 nose bridge to
// tip; 31-35 nose base (right to left); 36-41 right eye (36 outer corner, 39 inner corner,
// 37-38 upper lid, 40-41 lower lid); 42-47 left eye (42 inner, 45 outer); 48-59 outer lips
// (48 right corner, 51 upper mid-line, 54 left corner, 57 lower mid-line); 60-67 inner lips
// (60 right corner, 62 upper, 64 left corner, 66 lower).
//
// Definition of every point (MediaPipe vertex ids, weights), as in kLandmarks68:
//   jaw 0-8: the right half of the face outline 127-234-93-132-58-172-136-150-149-176-148-152
//     sampled at 9 equal arc-length steps; 9-16 the X mirror of 7..0 on the left half.
//   brows: midpoints of the upper/lower brow-outline edges (63|53, 105|52, 66|65, 107|55 and
//     mirrors 336|285, 296|295, 334|282, 293|283); the outer ends 17/26 are 70|156 and 300|383
//     (dlib puts them lower and more lateral than MediaPipe's outline, checked on portraits).
//   nose: 27 = 168 (nasion), 28 = 0.4·6 + 0.6·197, 29 = 0.61·195 + 0.39·5, 30 = 4 (tip);
//     31..35 = 98, 97, 2, 326, 327.
//   eyes: corners 33, 133, 362, 263; lids at 1/3 and 2/3 of the lid contour.
//   lips: corners 61, 291 (outer), 78, 308 (inner); mid-line 0, 17, 13, 14; others on the
//     lip contours at the x of the cupid's-bow peaks (37, 267).
#ifndef AVATAR_COMMON_HEAD_LANDMARKS68_H_
#define AVATAR_COMMON_HEAD_LANDMARKS68_H_

#include <array>
#include <functional>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"

namespace avatar::head {

constexpr int kNumLandmarks68 = 68;

// A point on the surface: sum_k weight[k] * position(vertex[k]); weights sum to 1. Unused
// slots have weight 0 (and repeat vertex[0]).
struct SurfacePoint {
  std::array<int, 3> vertex = {0, 0, 0};
  std::array<float, 3> weight = {1.f, 0.f, 0.f};
};

// The frontal definition of all 68 points (jaw points for a frontal view).
const std::array<SurfacePoint, kNumLandmarks68>& FrontalLandmarks68();

// The 13 expression-stable points used for f_pose (METHOD.md §1): 27-35, 36, 39, 42, 45.
constexpr std::array<int, 13> kPoseLandmarks = {27, 28, 29, 30, 31, 32, 33,
                                                34, 35, 36, 39, 42, 45};
// dlib index of each point's left/right mirror partner (e.g. 0<->16, 36<->45, 8<->8).
const std::array<int, kNumLandmarks68>& MirroredLandmark68();

Eigen::Vector3d EvalSurfacePoint(const Eigen::Matrix3Xf& positions, const SurfacePoint& p);

// The 68 markers on `mesh` (head frame, metres) with the frontal jaw line.
// INVALID_ARGUMENT when the mesh does not carry the MediaPipe vertices.
absl::StatusOr<std::array<Eigen::Vector3d, kNumLandmarks68>> TemplateMarkers68(
    const HeadMesh& mesh);
// Same on deformed positions of the same topology (e.g. the rig's S(w)).
absl::StatusOr<std::array<Eigen::Vector3d, kNumLandmarks68>> Markers68(
    const Eigen::Matrix3Xf& positions);

// Frontal 2D projection: orthographic onto the head frame's X-Y plane (metres, +X = subject's
// left = image right, +Y UP). To compare with image landmarks (y down) negate y; only
// similarity-invariant uses (Umeyama alignment) are intended.
absl::StatusOr<std::array<Eigen::Vector2d, kNumLandmarks68>> TemplateFrontal2D(
    const HeadMesh& mesh);

// --- Sliding jaw contour -------------------------------------------------------------------
// For each jaw landmark k (0..16), a "row" of face vertices that the silhouette can pass
// through: vertices near the frontal ray from the face centre (between the nose tip and the
// mouth) through the frontal point k, on its outer half.
struct JawContourRows {
  std::array<std::vector<int>, 17> rows;
  Eigen::Vector3d centre_head;                   // face centre, head frame
  std::array<Eigen::Vector3d, 17> outward_head;  // row direction in the X-Y plane, unit
};
absl::StatusOr<JawContourRows> BuildJawContourRows(const HeadMesh& mesh);

// Maps a head-frame point to image coordinates (any 2D convention; perspective allowed).
using ProjectFn = std::function<Eigen::Vector2d(const Eigen::Vector3d& point_head)>;

// Pose-dependent jaw points: for each row the vertex whose projection lies furthest out along
// the row's projected outward direction, i.e. on the silhouette for the side turning away
// and at the face outline for the side turning toward the camera. `positions` may be
// deformed (same topology as the mesh the rows came from).
std::array<SurfacePoint, 17> PickJawContour(const JawContourRows& rows,
                                            const Eigen::Matrix3Xf& positions,
                                            const ProjectFn& project);

// All 68 markers (head frame) for a view: frontal definition for 17-67, PickJawContour for
// 0-16. cam_from_head_rotation is the view rotation; the pick uses an orthographic camera
// looking down -Z of the camera frame (x right, y up).
absl::StatusOr<std::array<Eigen::Vector3d, kNumLandmarks68>> PosedMarkers68(
    const HeadMesh& mesh, const Eigen::Matrix3Xf& positions,
    const Eigen::Matrix3d& cam_from_head_rotation);

}  // namespace avatar::head

#endif  // AVATAR_COMMON_HEAD_LANDMARKS68_H_

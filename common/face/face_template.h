// The face template: 68 3D markers on the template head (iBUG 68-point layout) plus the
// index sets the features use (13 expression-stable points, expression part groups).
// The markers are an INPUT to every feature so the head model's own markers can replace
// the stand-in set below (see StandInFaceTemplate()).
#ifndef AVATAR_COMMON_FACE_FACE_TEMPLATE_H_
#define AVATAR_COMMON_FACE_FACE_TEMPLATE_H_

#include <array>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"

namespace avatar::face {

inline constexpr int kNumLandmarks = 68;

using Landmarks2d = std::array<Eigen::Vector2d, kNumLandmarks>;
using Markers3d = std::array<Eigen::Vector3d, kNumLandmarks>;

// METHOD.md §1: the 13 landmarks that barely move with expression (0-based): nose bridge
// 27-30, nose base 31-35, eye corners 36, 39, 42, 45.
inline constexpr std::array<int, 13> kStableIndices = {27, 28, 29, 30, 31, 32, 33,
                                                       34, 35, 36, 39, 42, 45};

// A part group of the expression feature: landmarks aligned together to the template.
struct PartGroup {
  std::string name;
  std::vector<int> indices;
};

// Expression part groups (METHOD.md §1): each eye with its brow, and the mouth (outer and
// inner lip contours; jaw opening shows in the inner-lip gap). iBUG "right" = the
// subject's right = the image's left in an unmirrored frontal photo.
const std::vector<PartGroup>& ExpressionPartGroups();
// Length of the expression feature: 2 values per landmark over all part groups.
int ExpressionFeatureSize();

// Head frame (units: millimetres): x = image right at the frontal pose, y = image down,
// z = away from the camera (right-handed, OpenCV camera convention); the face looks
// toward -z, so the nose tip has the most negative z. Origin: between the inner eye
// corners.
struct FaceTemplate {
  std::string name;      // where the markers came from, for logs and manifests
  Markers3d markers_head;  // 68 markers in the head frame, mm
  // Frontal 2D template landmarks: the markers projected at zero pose, (x, y) of the head
  // frame. METHOD.md §1 aligns detected landmarks to these.
  Landmarks2d Frontal2d() const;
  // Checks finiteness and that the face is not degenerate (eye corners apart, nose in
  // front of the eyes).
  absl::Status Validate() const;
};

// The stand-in template used until the head model's markers (common/head/landmarks68.h)
// are wired in. Derivation, in face_template.cc:
//  * x, y: dlib's own mean shape, i.e. the `initial_shape` vector stored in
//    /usr/share/dlib/shape_predictor_68_face_landmarks.dat (68 points in the unit box of
//    dlib's HOG detector rectangle; already left-right symmetric), scaled so that the
//    outer eye corners 36-45 are 90 mm apart (adult biocular width ex-ex, Farkas 1994:
//    ~88-91 mm).
//  * z: constructed from anthropometric facial depth proportions (nose tip ~35 mm in front
//    of the inner eye corners, outer eye corners ~18 mm behind them, mouth corners behind
//    the lips' midline, jaw line receding toward the ears); see the per-landmark table.
// It is a generic adult face, not a measured 3D scan.
FaceTemplate StandInFaceTemplate();

// Adapter for the head model's own markers (common/head/landmarks68.h TemplateMarkers68 /
// Markers68): that head frame is metres, +X image right, +Y up, +Z toward the viewer; this
// template's frame is mm, y down, z away, so (x, y, z)_here = 1000 * (x, -y, -z)_head.
// The origin is irrelevant to every feature (all are translation invariant).
FaceTemplate FaceTemplateFromHeadMarkers(const std::array<Eigen::Vector3d, kNumLandmarks>& markers_head_m,
                                         std::string name);

// dlib's mean shape (see above) in detector-box units [0,1]^2: the face analyzer uses it
// to turn tracked landmarks back into the box the shape predictor expects.
const Landmarks2d& DlibMeanShapeBox();

}  // namespace avatar::face

#endif  // AVATAR_COMMON_FACE_FACE_TEMPLATE_H_

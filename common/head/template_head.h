// Loads the MediaPipe canonical face and closes it into the template head: scalp, back of
// the head, neck with a bottom cap, ear bumps; labels parts, regions and vertex groups.
#ifndef AVATAR_COMMON_HEAD_TEMPLATE_HEAD_H_
#define AVATAR_COMMON_HEAD_TEMPLATE_HEAD_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/head/canonical_mesh.h"
#include "common/head/head_mesh.h"

namespace avatar::head {

constexpr char kCanonicalMeshFile[] = "geometry_pipeline_metadata_landmarks.binarypb";

// Shape of the added skull, in the head frame (metres). The skull is the radial surface of a
// union of convex pieces (cranium half-ellipsoids, a jaw ellipsoid, a neck cylinder) seen
// from the cranium centre, blended into the face outline; see skull.cc.
struct SkullOptions {
  float cranium_centre_y_m = 0.025f;   // centre of the cranium (and of the radial map)
  float cranium_centre_z_m = -0.045f;
  float cranium_half_width_m = 0.080f;   // X semi-axis
  float cranium_half_height_m = 0.109f;  // Y semi-axis (top of head at centre_y + this)
  float cranium_front_m = 0.090f;        // Z semi-axis toward the face
  float cranium_back_m = 0.090f;         // Z semi-axis toward the back (back of head)
  float jaw_centre_y_m = -0.025f;        // jaw ellipsoid: fills behind the lower face
  float jaw_centre_z_m = -0.020f;
  float jaw_half_width_m = 0.072f;
  float jaw_half_height_m = 0.070f;
  float jaw_half_depth_m = 0.068f;
  float neck_radius_m = 0.056f;          // neck cylinder, vertical axis at x = 0
  float neck_axis_z_m = -0.035f;
  float neck_bottom_y_m = -0.200f;       // flat bottom cap
  float ear_height_m = 0.012f;           // outward bump at each ear; 0 disables
  bool tongue = true;                    // add a tongue part (for tongueOut)
  int rings = 24;                        // rings of vertices from face outline to back pole
  int ring_subdivision = 2;              // extra vertices per outline segment on the rings
  absl::Status Validate() const;
};

struct TemplateOptions {
  // Path of geometry_pipeline_metadata_landmarks.binarypb. Empty: ResolveCanonicalMeshPath.
  std::string canonical_mesh_path;
  SkullOptions skull;
  absl::Status Validate() const;
};

// Where the canonical mesh is looked for, first hit wins:
//   1. $AVATAR_ASSETS_DIR/geometry_pipeline_metadata_landmarks.binarypb
//   2. ./third_party/assets/<file> (the repo root as working directory: tests, dev runs)
//   3. <repo>/third_party/assets/<file> with <repo> the source tree this was built from
//   4. /usr/local/share/avatar/assets/<file>, /usr/share/avatar/assets/<file> (installs)
// NOT_FOUND (listing the places tried and how to fetch) when none exists.
absl::StatusOr<std::string> ResolveCanonicalMeshPath();

// Builds the head from a parsed canonical mesh (the 468-vertex MediaPipe model).
absl::StatusOr<HeadMesh> BuildTemplateHead(const CanonicalFaceMesh& canonical,
                                           const SkullOptions& skull = {});

// Reads the canonical mesh and builds the head.
absl::StatusOr<HeadMesh> LoadTemplateHead(const TemplateOptions& options = {});

// Internal steps, exposed for tests.
// Appends the skull/neck surface to `mesh` (which holds the scaled face only).
absl::Status CloseHead(const SkullOptions& skull, HeadMesh* mesh);
// Appends a closed tongue inside the mouth, behind the inner lips.
absl::Status AddTongue(HeadMesh* mesh);
// Fills triangle/vertex regions and parts for the whole mesh, and the named groups.
absl::Status LabelHead(HeadMesh* mesh);

}  // namespace avatar::head

#endif  // AVATAR_COMMON_HEAD_TEMPLATE_HEAD_H_

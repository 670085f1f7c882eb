// The template head as a triangle mesh with semantic labels: parts (face, scalp, neck, eyes,
// mouth), segmentation regions (§4.1) and named vertex groups used by the rig.
#ifndef AVATAR_COMMON_HEAD_HEAD_MESH_H_
#define AVATAR_COMMON_HEAD_HEAD_MESH_H_

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace avatar::head {

// Head frame ("head"): metres, right-handed, +Y up, +Z out of the face toward a viewer who
// looks at it frontally, +X toward the subject's LEFT (the viewer's right). Origin: MediaPipe's
// canonical-model origin, on the mid-sagittal plane about 2.4 cm in front of the ear line and
// 0.7 cm below the ear-top height (nose tip ≈ (0, -0.005, 0.076), chin ≈ (0, -0.094, 0.043)).
// ARKit's "Left" means the subject's left, i.e. +X.

// Coarse parts, for materials and for what a shape may move.
enum class Part : uint8_t {
  kFace = 0,           // the 468 MediaPipe vertices outside eyes and mouth opening
  kEyeLeft = 1,        // surface filling the subject's left eye opening (+X)
  kEyeRight = 2,
  kMouthInterior = 3,  // surface filling the inner-lip opening
  kScalp = 4,          // added: forehead-to-back skull, ears
  kNeck = 5,           // added: under the jaw and the neck, bottom cap included
  kTongue = 6,         // added: closed tongue inside the mouth, hidden at rest (tongueOut)
};
constexpr int kNumParts = 7;
const char* PartName(Part part);

// Segmentation regions (§4.1). Their shared borders are the tracked curves: outer lip (lip vs
// skin), inner lip (lip vs mouth interior), upper/lower eyelid (eye vs upper lid / cheek),
// brows, nose outline, jaw line (cheek/chin vs neck) and face outline (face vs scalp).
enum class Region : uint8_t {
  kScalp = 0,
  kNeck,
  kForehead,
  kBrowLeft,
  kBrowRight,
  kUpperLidLeft,
  kUpperLidRight,
  kEyeLeft,
  kEyeRight,
  kNose,
  kCheekLeft,
  kCheekRight,
  kUpperLip,
  kLowerLip,
  kMouthInterior,
  kChin,
};
constexpr int kNumRegions = 16;
const char* RegionName(Region region);
// Flat 8-bit sRGB colour per region: the T_seg texture. Colours are distinct with every pair
// at least kMinSegColourDistance apart in RGB so a decoder can classify them.
std::array<uint8_t, 3> RegionColor(Region region);
constexpr int kMinSegColourDistance = 60;
// Inverse of RegionColor: the region whose colour is nearest to rgb (Euclidean).
Region NearestRegion(const std::array<uint8_t, 3>& rgb);

struct HeadMesh {
  Eigen::Matrix3Xf positions;  // metres, head frame, one column per vertex
  // Texture coordinates in glTF convention: (0,0) is the image's top-left corner, v down.
  // Atlas: the MediaPipe face UVs scaled into kFaceUvRect, the scalp/neck polar map in the
  // disc kScalpUvCentre/kScalpUvRadius, the tongue (top-down projection) in kTongueUvRect;
  // none of them overlap.
  Eigen::Matrix2Xf uvs;
  Eigen::Matrix3Xi triangles;  // vertex indices, counter-clockwise seen from outside

  std::vector<Part> vertex_part;        // per vertex
  std::vector<Region> vertex_region;    // per vertex: the region of most incident triangles
  std::vector<Part> triangle_part;      // per triangle
  std::vector<Region> triangle_region;  // per triangle (use this for T_seg renders)

  // Vertices [0, num_canonical) are MediaPipe's canonical vertices in their original order, so
  // MediaPipe indices are valid vertex indices here.
  int num_canonical = 0;
  // Triangles [tongue_triangle_begin, end) are the tongue (a separate closed part); -1: none.
  int tongue_triangle_begin = -1;
  // weld[v]: the lowest-index vertex at the same position (v itself when unique). Vertices are
  // duplicated only where the UV atlas has a seam (the face outline); deformations keep
  // duplicates together.
  std::vector<int> weld;
  // mirror[v]: the vertex at the X-mirrored position (itself on the mid-plane).
  std::vector<int> mirror;
  // Named vertex groups (see face_topology.h for the curves); sorted indices.
  std::map<std::string, std::vector<int>> groups;

  int num_vertices() const { return static_cast<int>(positions.cols()); }
  int num_triangles() const { return static_cast<int>(triangles.cols()); }
};

// UV atlas layout (glTF UV units).
constexpr float kFaceUvScale = 0.6f;       // face uv' = kFaceUvScale * uv + kFaceUvOffset
constexpr float kFaceUvOffsetU = 0.0f;
constexpr float kFaceUvOffsetV = 0.0f;
constexpr float kScalpUvCentreU = 0.78f;   // scalp + neck polar disc
constexpr float kScalpUvCentreV = 0.78f;
constexpr float kScalpUvRadius = 0.21f;
constexpr float kTongueUvMinU = 0.05f, kTongueUvMaxU = 0.45f;  // kTongueUvRect
constexpr float kTongueUvMinV = 0.65f, kTongueUvMaxV = 0.95f;

}  // namespace avatar::head

#endif  // AVATAR_COMMON_HEAD_HEAD_MESH_H_

// Procedural authoring of the 52 ARKit shapes on the template head. Each shape is built from
// "handles" (named curves or region vertex sets with explicit displacements) and "drags"
// (neighbouring vertices of allowed regions following the nearest handle with a smooth
// falloff). Left shapes are authored; right shapes are their exact X mirrors; symmetric shapes
// are symmetrised. Amplitudes are in metres and chosen to look like ARKit's at weight 1.
#include <algorithm>
#include <cmath>
#include <set>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/head/face_topology.h"
#include "common/rig/rig.h"

namespace avatar::rig {
namespace {

using head::HeadMesh;
using head::Part;
using head::Region;
namespace topo = head::topo;
using V3 = Eigen::Vector3f;

constexpr float kDegToRad = 3.14159265358979323846f / 180.0f;
constexpr float kPi = 3.14159265358979323846f;

float SmoothStep(float x) {
  x = std::clamp(x, 0.f, 1.f);
  return x * x * (3.f - 2.f * x);
}

// Side of the face a Left shape may touch: x > -kMidlineSlackM (mid-line vertices included).
constexpr float kMidlineSlackM = 0.003f;

class Author {
 public:
  explicit Author(const HeadMesh& mesh) : m_(mesh), d_(Eigen::Matrix3Xf::Zero(3, mesh.num_vertices())) {
    const auto& g = mesh.groups;
    for (const char* name : {"region:upper_lip", "lip_outer_upper", "lip_inner_upper"}) {
      for (int v : g.at(name)) upper_lip_.insert(v);
    }
    for (const char* name : {"region:lower_lip", "lip_outer_lower", "lip_inner_lower"}) {
      for (int v : g.at(name)) lower_lip_.insert(v);
    }
    // Lip corners belong to neither lip: they get half of each lip's motion.
    for (const auto& chain : {topo::kLipCornerLeft, topo::kLipCornerRight}) {
      for (int v : chain) {
        upper_lip_.erase(v);
        lower_lip_.erase(v);
        corners_.insert(v);
      }
    }
  }

  const HeadMesh& mesh() const { return m_; }
  V3 P(int v) const { return m_.positions.col(v); }
  void Reset() { d_.setZero(); locked_.assign(m_.num_vertices(), false); }
  const Eigen::Matrix3Xf& delta() const { return d_; }
  Eigen::Matrix3Xf& mutable_delta() { return d_; }

  // Only vertices of these regions, on the given side (+1 left, -1 right, 0 both).
  std::vector<bool> Mask(std::initializer_list<Region> regions, int side) const {
    std::vector<bool> mask(m_.num_vertices(), false);
    for (int v = 0; v < m_.num_canonical; ++v) {
      if (side > 0 && m_.positions(0, v) < -kMidlineSlackM) continue;
      if (side < 0 && m_.positions(0, v) > kMidlineSlackM) continue;
      for (Region r : regions) mask[v] = mask[v] || m_.vertex_region[v] == r;
    }
    return mask;
  }

  // Moves a handle vertex (accumulates) and locks it against drags of the same shape.
  void Move(int v, const V3& delta) {
    d_.col(v) += delta;
    locked_[v] = true;
  }
  // Each unlocked masked vertex follows its nearest handle within radius_m, scaled by
  // attenuation * smoothstep(1 - d / radius).
  void Drag(const std::vector<int>& handles, const std::vector<V3>& handle_delta,
            const std::vector<bool>& mask, float radius_m, float attenuation) {
    for (int v = 0; v < m_.num_vertices(); ++v) {
      if (!mask[v] || locked_[v]) continue;
      int best = -1;
      float best_d = radius_m;
      for (size_t h = 0; h < handles.size(); ++h) {
        const float dist = (P(v) - P(handles[h])).norm();
        if (dist < best_d) { best_d = dist; best = static_cast<int>(h); }
      }
      if (best >= 0) d_.col(v) += attenuation * SmoothStep(1.f - best_d / radius_m) * handle_delta[best];
    }
  }
  // Adds weight(v) * delta(v) for masked vertices, weight = smoothstep(1 - |p - centre| / r).
  template <typename DeltaFn>
  void Blob(const V3& centre, float radius_m, const std::vector<bool>& mask, DeltaFn delta) {
    for (int v = 0; v < m_.num_vertices(); ++v) {
      if (!mask[v]) continue;
      const float w = SmoothStep(1.f - (P(v) - centre).norm() / radius_m);
      if (w > 0.f) d_.col(v) += w * delta(v);
    }
  }
  // Lip vertex sets (canonical vertices).
  const std::set<int>& upper_lip() const { return upper_lip_; }
  const std::set<int>& lower_lip() const { return lower_lip_; }
  const std::set<int>& corners() const { return corners_; }

 private:
  const HeadMesh& m_;
  Eigen::Matrix3Xf d_;
  std::vector<bool> locked_;
  std::set<int> upper_lip_, lower_lip_, corners_;
};

// Profile along a lid chain: 0 at the corners, 1 in the middle.
float LidProfile(int i, int n) { return std::sin(kPi * i / (n - 1)); }

// Moves the left upper and lower lids: handles get profile * upper/lower, skin follows.
void Lids(Author* a, const V3& upper, const V3& lower, float drag_radius_m, float drag_att) {
  std::vector<int> uh, lh;
  std::vector<V3> ud, ld;
  const int n = static_cast<int>(topo::kEyeLeftUpper.size());
  for (int i = 1; i + 1 < n; ++i) {
    const float p = LidProfile(i, n);
    a->Move(topo::kEyeLeftUpper[i], p * upper);
    a->Move(topo::kEyeLeftLower[i], p * lower);
    uh.push_back(topo::kEyeLeftUpper[i]);
    ud.push_back(p * upper);
    lh.push_back(topo::kEyeLeftLower[i]);
    ld.push_back(p * lower);
  }
  a->Drag(uh, ud, a->Mask({Region::kUpperLidLeft}, +1), drag_radius_m, drag_att);
  a->Drag(lh, ld, a->Mask({Region::kCheekLeft}, +1), drag_radius_m, drag_att);
}

void EyeBlinkLeft(Author* a) {
  // Upper lid travels 80 % of the gap, lower lid 20 %: they meet, the gap closes.
  std::vector<int> uh, lh;
  std::vector<V3> ud, ld;
  const int n = static_cast<int>(topo::kEyeLeftUpper.size());
  for (int i = 1; i + 1 < n; ++i) {
    const int u = topo::kEyeLeftUpper[i], l = topo::kEyeLeftLower[i];
    const V3 gap = a->P(l) - a->P(u);
    a->Move(u, 0.8f * gap);
    a->Move(l, -0.2f * gap);
    uh.push_back(u);
    ud.push_back(0.8f * gap);
    lh.push_back(l);
    ld.push_back(-0.2f * gap);
  }
  a->Drag(uh, ud, a->Mask({Region::kUpperLidLeft}, +1), 0.012f, 0.45f);
  a->Drag(lh, ld, a->Mask({Region::kCheekLeft}, +1), 0.008f, 0.4f);
}

std::vector<int> BrowVertices(const Author& a, bool left) {
  const auto& m = a.mesh();
  std::set<int> s(m.groups.at(left ? "brow_left" : "brow_right").begin(),
                  m.groups.at(left ? "brow_left" : "brow_right").end());
  for (int v : m.groups.at(left ? "region:brow_left" : "region:brow_right")) s.insert(v);
  return {s.begin(), s.end()};
}

// Brow motion: each brow vertex moves by weight(|x|) * delta; forehead and lid follow.
template <typename WeightFn>
void Brow(Author* a, bool left, const V3& delta, WeightFn weight) {
  std::vector<int> h;
  std::vector<V3> d;
  for (int v : BrowVertices(*a, left)) {
    const V3 dv = weight(std::abs(a->P(v).x())) * delta;
    a->Move(v, dv);
    h.push_back(v);
    d.push_back(dv);
  }
  const int side = left ? +1 : -1;
  a->Drag(h, d, a->Mask({Region::kForehead}, side), 0.02f, 0.55f);
  a->Drag(h, d, a->Mask({left ? Region::kUpperLidLeft : Region::kUpperLidRight}, side), 0.012f, 0.35f);
}

// Lip vertices on the left side with a weight fading across the mid-line.
// Left and right weights sum to 1 on every vertex, so Left + Right = the whole lip.
float LeftHalfWeight(float x) { return SmoothStep((x + 0.004f) / 0.008f); }

std::vector<bool> MouthMask(const Author& a, int side) {
  return a.Mask({Region::kUpperLip, Region::kLowerLip, Region::kCheekLeft, Region::kCheekRight,
                 Region::kChin},
                side);
}

// Moves lip vertices: upper/lower/corner sets get their deltas times weight(v).
template <typename Fn>
void Lips(Author* a, Fn delta_of) {
  for (int v : a->upper_lip()) a->Move(v, delta_of(v, 1));
  for (int v : a->lower_lip()) a->Move(v, delta_of(v, -1));
  for (int v : a->corners()) a->Move(v, delta_of(v, 0));
}

void Drag(Author* a, const std::vector<bool>& mask, float radius, float att) {
  std::vector<int> h;
  std::vector<V3> d;
  for (int v = 0; v < a->mesh().num_canonical; ++v) {
    if (a->delta().col(v).squaredNorm() > 0.f) {
      h.push_back(v);
      d.push_back(a->delta().col(v));
    }
  }
  a->Drag(h, d, mask, radius, att);
}

// Authors the LEFT (or symmetric) version of shape s into a's delta.
void AuthorShape(int s, Author* a) {
  const auto& m = a->mesh();
  const V3 corner = a->P(topo::kMouthCornerLeft);
  const V3 mouth_centre = 0.5f * (a->P(topo::kUpperLipInner) + a->P(topo::kLowerLipInner));
  switch (s) {
    case kEyeBlinkLeft: EyeBlinkLeft(a); break;
    case kEyeLookDownLeft: Lids(a, V3(0, -0.0025f, 0), V3(0, -0.001f, 0), 0.01f, 0.5f); break;
    case kEyeLookInLeft: Lids(a, V3(-0.001f, 0, 0), V3(-0.001f, 0, 0), 0.008f, 0.4f); break;
    case kEyeLookOutLeft: Lids(a, V3(0.001f, 0, 0), V3(0.001f, 0, 0), 0.008f, 0.4f); break;
    case kEyeLookUpLeft: Lids(a, V3(0, 0.002f, 0), V3(0, 0.001f, 0), 0.01f, 0.5f); break;
    case kEyeSquintLeft: Lids(a, V3(0, -0.0008f, 0), V3(0, 0.002f, 0.0005f), 0.015f, 0.6f); break;
    case kEyeWideLeft: Lids(a, V3(0, 0.0025f, 0.0005f), V3(0, -0.0005f, 0), 0.012f, 0.6f); break;
    case kJawForward: case kJawLeft: case kJawOpen: break;  // skinning only
    case kMouthClose:
      // De-skinned: with the jaw open the lips meet; alone the lips press into each other.
      Lips(a, [](int, int lip) -> V3 { return V3(0, lip > 0 ? -0.004f : lip < 0 ? 0.012f : 0.004f, 0); });
      Drag(a, a->Mask({Region::kChin}, 0), 0.015f, 0.5f);
      break;
    case kMouthFunnel:
      Lips(a, [&](int v, int lip) -> V3 {
        const V3 p = a->P(v);
        const bool inner = std::count(topo::kLipInnerUpper.begin(), topo::kLipInnerUpper.end(), v) ||
                           std::count(topo::kLipInnerLower.begin(), topo::kLipInnerLower.end(), v);
        const float open = inner ? 0.002f * lip : 0.f;
        return V3(-0.25f * p.x(), open, 0.005f);
      });
      Drag(a, MouthMask(*a, 0), 0.012f, 0.3f);
      break;
    case kMouthPucker:
      Lips(a, [&](int v, int lip) -> V3 {
        const V3 p = a->P(v);
        return V3(-0.35f * p.x(), -0.001f * lip, 0.008f);
      });
      Drag(a, MouthMask(*a, 0), 0.012f, 0.3f);
      break;
    case kMouthLeft:
      a->Blob(mouth_centre, 0.04f, MouthMask(*a, 0), [](int) -> V3 { return V3(0.006f, 0, 0); });
      break;
    case kMouthSmileLeft:
      a->Blob(corner, 0.028f, MouthMask(*a, +1), [](int) -> V3 { return V3(0.004f, 0.006f, -0.002f); });
      break;
    case kMouthFrownLeft:
      a->Blob(corner, 0.028f, MouthMask(*a, +1), [](int) -> V3 { return V3(0.001f, -0.005f, 0); });
      break;
    case kMouthDimpleLeft:
      a->Blob(corner, 0.022f, MouthMask(*a, +1), [](int) -> V3 { return V3(0.002f, 0, -0.003f); });
      break;
    case kMouthStretchLeft:
      a->Blob(corner, 0.03f, MouthMask(*a, +1), [](int) -> V3 { return V3(0.005f, -0.002f, -0.001f); });
      break;
    case kMouthRollLower:
      for (int v : a->lower_lip()) a->Move(v, V3(0, 0.002f, -0.004f));
      break;
    case kMouthRollUpper:
      for (int v : a->upper_lip()) a->Move(v, V3(0, -0.002f, -0.004f));
      break;
    case kMouthShrugLower:
      for (int v : a->lower_lip()) a->Move(v, V3(0, 0.003f, 0.002f));
      Drag(a, a->Mask({Region::kChin}, 0), 0.02f, 0.6f);
      break;
    case kMouthShrugUpper:
      for (int v : a->upper_lip()) a->Move(v, V3(0, 0.002f, 0.002f));
      break;
    case kMouthPressLeft:
      Lips(a, [&](int v, int lip) -> V3 {
        return LeftHalfWeight(a->P(v).x()) * V3(0, -0.001f * lip, -0.001f);
      });
      break;
    case kMouthLowerDownLeft:
      for (int v : a->lower_lip()) a->Move(v, LeftHalfWeight(a->P(v).x()) * V3(0, -0.004f, 0.001f));
      Drag(a, a->Mask({Region::kChin, Region::kCheekLeft}, +1), 0.012f, 0.4f);
      break;
    case kMouthUpperUpLeft:
      for (int v : a->upper_lip()) a->Move(v, LeftHalfWeight(a->P(v).x()) * V3(0, 0.004f, 0.001f));
      Drag(a, a->Mask({Region::kCheekLeft}, +1), 0.01f, 0.4f);
      break;
    case kBrowDownLeft:
      Brow(a, true, V3(-0.001f, -0.004f, 0), [](float) { return 1.f; });
      break;
    case kBrowInnerUp:
      for (bool left : {true, false}) {
        Brow(a, left, V3(0, 0.006f, 0), [](float ax) { return SmoothStep((0.045f - ax) / 0.03f); });
      }
      break;
    case kBrowOuterUpLeft:
      Brow(a, true, V3(0, 0.005f, 0), [](float ax) { return SmoothStep((ax - 0.02f) / 0.03f); });
      break;
    case kCheekPuff:
      for (int side : {+1, -1}) {
        const V3 c(side * 0.045f, -0.035f, 0.035f);
        a->Blob(c, 0.035f, a->Mask({side > 0 ? Region::kCheekLeft : Region::kCheekRight}, side),
                [side](int) -> V3 { return V3(side * 0.006f, 0, 0.002f); });
      }
      break;
    case kCheekSquintLeft:
      a->Blob(V3(0.04f, 0.0f, 0.045f), 0.025f, a->Mask({Region::kCheekLeft}, +1),
              [](int) -> V3 { return V3(0, 0.003f, 0.001f); });
      break;
    case kNoseSneerLeft:
      a->Blob(V3(0.014f, -0.005f, 0.055f), 0.018f,
              a->Mask({Region::kNose, Region::kCheekLeft, Region::kUpperLip}, +1),
              [](int) -> V3 { return V3(0.0005f, 0.003f, 0); });
      break;
    case kTongueOut:
      for (int v = 0; v < m.num_vertices(); ++v) {
        if (m.vertex_part[v] == Part::kTongue) a->Move(v, V3(0, -0.004f, 0.036f));
      }
      break;
    default:
      break;
  }
}

bool IsRightShape(int s) { return MirrorShape(s) != s && std::string(ArkitShapeNames()[s]).find("Right") != std::string::npos; }

// delta of the X-mirrored shape: D'[v] = diag(-1, 1, 1) D[mirror[v]].
Eigen::Matrix3Xf Mirrored(const HeadMesh& m, const Eigen::Matrix3Xf& d) {
  Eigen::Matrix3Xf out(3, d.cols());
  for (int v = 0; v < d.cols(); ++v) {
    out.col(v) = d.col(m.mirror[v]);
    out(0, v) = -out(0, v);
  }
  return out;
}

// Jaw weight M: 1 on the lower lip, chin and jaw, 0 on the upper lip and above, smooth on the
// cheeks along a line from the mouth corner up to the jaw hinge; fades out toward the back
// and down the neck so the nape and the neck's bottom never move.
Eigen::VectorXf JawWeights(const Author& a) {
  const HeadMesh& m = a.mesh();
  Eigen::VectorXf w(m.num_vertices());
  for (int v = 0; v < m.num_vertices(); ++v) {
    const V3 p = a.P(v);
    const float ax = std::abs(p.x());
    const float y_ref = ax <= 0.025f ? -0.043f
                                     : -0.043f + 0.038f * std::min(1.f, (ax - 0.025f) / 0.05f);
    float mv = SmoothStep(0.5f + (y_ref - p.y()) / 0.016f);
    mv *= SmoothStep((p.z() + 0.035f) / 0.03f);
    mv *= SmoothStep((p.y() + 0.15f) / 0.05f);
    w[v] = mv;
  }
  for (int v : a.upper_lip()) w[v] = 0.f;
  for (int v : a.lower_lip()) w[v] = 1.f;
  for (int v : a.corners()) w[v] = 0.5f;
  for (int v = 0; v < m.num_vertices(); ++v) {
    if (m.vertex_part[v] == Part::kTongue) w[v] = 1.f;
    if (m.vertex_part[v] == Part::kEyeLeft || m.vertex_part[v] == Part::kEyeRight) w[v] = 0.f;
  }
  // Exactly mirror-symmetric M.
  Eigen::VectorXf sym(w.size());
  for (int v = 0; v < m.num_vertices(); ++v) sym[v] = 0.5f * (w[v] + w[m.mirror[v]]);
  // The scalp never moves with the jaw; seam duplicates then copy their face vertex.
  for (int v = m.num_canonical; v < m.num_vertices(); ++v) {
    if (m.vertex_region[v] == Region::kScalp || m.vertex_region[m.mirror[v]] == Region::kScalp) {
      sym[v] = 0.f;
    }
  }
  for (int v = 0; v < m.num_vertices(); ++v) sym[v] = sym[m.weld[v]];
  return sym;
}

}  // namespace

absl::StatusOr<Rig> BuildArkitRig(const HeadMesh& mesh, const RigOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  if (mesh.num_canonical != topo::kNumCanonicalVertices || mesh.mirror.size() != static_cast<size_t>(mesh.num_vertices()) ||
      mesh.weld.size() != static_cast<size_t>(mesh.num_vertices()) || !mesh.groups.count("region:upper_lip")) {
    return absl::InvalidArgumentError(
        "BuildArkitRig needs a labelled template head (head::LoadTemplateHead)");
  }
  Author a(mesh);
  Rig rig;
  rig.neutral = mesh.positions;
  const int nv = mesh.num_vertices();
  std::vector<Eigen::Matrix3Xf> deltas(kNumArkitShapes);
  for (int s = 0; s < kNumArkitShapes; ++s) {
    if (IsRightShape(s)) continue;
    a.Reset();
    AuthorShape(s, &a);
    Eigen::Matrix3Xf d = a.delta();
    if (MirrorShape(s) == s) d = 0.5f * (d + Mirrored(mesh, d));  // symmetric shape
    // Seam duplicates move with the vertex they duplicate.
    for (int v = 0; v < nv; ++v) d.col(v) = d.col(mesh.weld[v]);
    deltas[s] = d;
  }
  for (int s = 0; s < kNumArkitShapes; ++s) {
    if (IsRightShape(s)) deltas[s] = Mirrored(mesh, deltas[MirrorShape(s)]);
  }

  std::vector<Eigen::Triplet<float>> trip;
  for (int s = 0; s < kNumArkitShapes; ++s) {
    for (int v = 0; v < nv; ++v) {
      for (int k = 0; k < 3; ++k) {
        if (deltas[s](k, v) != 0.f) trip.emplace_back(3 * v + k, s, deltas[s](k, v));
      }
    }
  }
  rig.deltas.resize(3 * nv, kNumArkitShapes);
  rig.deltas.setFromTriplets(trip.begin(), trip.end());
  rig.deltas.makeCompressed();

  rig.jaw_weight = JawWeights(a);
  for (int v = 0; v < nv; ++v) {
    if (rig.jaw_weight[v] > 0.f) rig.jaw_vertices.push_back(v);
  }
  // Jaw hinge (temporomandibular joint) on the mid-plane, just in front of the ear line.
  rig.jaw_pivot_head = V3(0.f, 0.002f, -0.018f);
  for (int s = 0; s < kNumArkitShapes; ++s) {
    rig.jaw_euler_rad[s].setZero();
    rig.jaw_translation_m[s].setZero();
  }
  rig.jaw_euler_rad[kJawOpen] = V3(options.jaw_open_deg * kDegToRad, 0, 0);
  rig.jaw_euler_rad[kJawLeft] = V3(0, options.jaw_side_deg * kDegToRad, 0);
  rig.jaw_translation_m[kJawLeft] = V3(options.jaw_side_m, 0, 0);
  rig.jaw_euler_rad[kJawRight] = V3(0, -options.jaw_side_deg * kDegToRad, 0);
  rig.jaw_translation_m[kJawRight] = V3(-options.jaw_side_m, 0, 0);
  rig.jaw_translation_m[kJawForward] = V3(0, 0, options.jaw_forward_m);
  return rig;
}

}  // namespace avatar::rig

// Part and region labels of the template head (§4.1 T_seg): flood fills of the face
// triangles bounded by the tracked curves, then position rules for the remaining skin.
#include <algorithm>
#include <array>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/head/face_topology.h"
#include "common/head/template_head.h"

namespace avatar::head {
namespace {

constexpr uint8_t kUnassigned = 255;
// A flood fill bigger than this leaked through a gap in its bounding curves.
constexpr int kMaxFloodTriangles = 200;

using Edge = std::pair<int, int>;
Edge MakeEdge(int a, int b) { return a < b ? Edge(a, b) : Edge(b, a); }

template <size_t N>
void AddChain(const std::array<int, N>& chain, std::set<Edge>* walls) {
  for (size_t i = 0; i + 1 < N; ++i) walls->insert(MakeEdge(chain[i], chain[i + 1]));
}

template <size_t N>
std::vector<int> Sorted(const std::array<int, N>& chain) {
  std::vector<int> v(chain.begin(), chain.end());
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  return v;
}

class FaceFlood {
 public:
  FaceFlood(const HeadMesh& mesh, int num_face_tris) : mesh_(mesh), n_(num_face_tris) {
    for (int t = 0; t < n_; ++t) {
      for (int k = 0; k < 3; ++k) {
        edge_tris_[MakeEdge(mesh.triangles(k, t), mesh.triangles((k + 1) % 3, t))].push_back(t);
      }
    }
  }
  // First triangle whose vertices all lie in `verts`, or -1.
  int SeedInside(const std::vector<int>& verts) const {
    for (int t = 0; t < n_; ++t) {
      bool all = true;
      for (int k = 0; k < 3; ++k) {
        all = all && std::binary_search(verts.begin(), verts.end(), mesh_.triangles(k, t));
      }
      if (all) return t;
    }
    return -1;
  }
  // First unassigned triangle using vertex v, or -1.
  int SeedAt(int v, const std::vector<uint8_t>& region) const {
    for (int t = 0; t < n_; ++t) {
      if (region[t] != kUnassigned) continue;
      for (int k = 0; k < 3; ++k) if (mesh_.triangles(k, t) == v) return t;
    }
    return -1;
  }
  // Assigns `label` to all unassigned triangles reachable from seed without crossing walls.
  absl::Status Fill(int seed, const std::set<Edge>& walls, Region label, std::vector<uint8_t>* region) {
    if (seed < 0) {
      return absl::InternalError(absl::StrCat("no seed triangle for region ", RegionName(label)));
    }
    std::vector<int> stack = {seed};
    (*region)[seed] = static_cast<uint8_t>(label);
    int count = 0;
    while (!stack.empty()) {
      const int t = stack.back();
      stack.pop_back();
      ++count;
      for (int k = 0; k < 3; ++k) {
        const Edge e = MakeEdge(mesh_.triangles(k, t), mesh_.triangles((k + 1) % 3, t));
        if (walls.count(e)) continue;
        for (int u : edge_tris_.at(e)) {
          if ((*region)[u] == kUnassigned) {
            (*region)[u] = static_cast<uint8_t>(label);
            stack.push_back(u);
          }
        }
      }
    }
    if (count > kMaxFloodTriangles) {
      return absl::InternalError(absl::StrCat("region ", RegionName(label), " leaked (", count,
                                              " triangles): its bounding curves are open"));
    }
    return absl::OkStatus();
  }

 private:
  const HeadMesh& mesh_;
  int n_;
  std::map<Edge, std::vector<int>> edge_tris_;
};

Region SkinRule(const Eigen::Vector3f& c) {
  const float ax = std::abs(c.x());
  const bool left = c.x() > 0.f;
  if (ax < 0.012f && c.y() > 0.034f) return Region::kForehead;  // glabella
  if (ax < 0.012f && c.y() > -0.005f) return Region::kNose;      // bridge
  if (c.y() > 0.046f || (c.y() > 0.040f && ax > 0.057f)) return Region::kForehead;
  if (c.y() > 0.026f && ax >= 0.012f && ax <= 0.060f) {
    return left ? Region::kUpperLidLeft : Region::kUpperLidRight;
  }
  if (c.y() < -0.0537f && ax < 0.035f) return Region::kChin;
  return left ? Region::kCheekLeft : Region::kCheekRight;
}

Part PartOfRegion(Region r) {
  switch (r) {
    case Region::kEyeLeft: return Part::kEyeLeft;
    case Region::kEyeRight: return Part::kEyeRight;
    case Region::kMouthInterior: return Part::kMouthInterior;
    case Region::kScalp: return Part::kScalp;
    case Region::kNeck: return Part::kNeck;
    default: return Part::kFace;
  }
}

}  // namespace

const char* PartName(Part part) {
  static constexpr const char* kNames[kNumParts] = {"face", "eye_left", "eye_right",
                                                    "mouth_interior", "scalp", "neck", "tongue"};
  return kNames[static_cast<int>(part)];
}

const char* RegionName(Region region) {
  static constexpr const char* kNames[kNumRegions] = {
      "scalp",      "neck",        "forehead",  "brow_left",  "brow_right",     "upper_lid_left",
      "upper_lid_right", "eye_left", "eye_right", "nose",     "cheek_left",     "cheek_right",
      "upper_lip",  "lower_lip",   "mouth_interior", "chin"};
  return kNames[static_cast<int>(region)];
}

std::array<uint8_t, 3> RegionColor(Region region) {
  // Channels from {0, 128, 255}: any two colours differ by >= 127 in some channel. Black is
  // left for the background of segmentation renders.
  static constexpr std::array<std::array<uint8_t, 3>, kNumRegions> kColours = {{
      {128, 128, 128},  // scalp
      {0, 128, 128},    // neck
      {255, 255, 128},  // forehead
      {128, 0, 0},      // brow_left
      {0, 0, 128},      // brow_right
      {255, 128, 0},    // upper_lid_left
      {0, 128, 255},    // upper_lid_right
      {255, 255, 255},  // eye_left
      {128, 255, 255},  // eye_right
      {255, 0, 255},    // nose
      {255, 128, 128},  // cheek_left
      {128, 128, 255},  // cheek_right
      {255, 0, 0},      // upper_lip
      {0, 255, 0},      // lower_lip
      {0, 0, 255},      // mouth_interior
      {128, 255, 0},    // chin
  }};
  return kColours[static_cast<int>(region)];
}

Region NearestRegion(const std::array<uint8_t, 3>& rgb) {
  int best = 0;
  int best_d = 1 << 30;
  for (int r = 0; r < kNumRegions; ++r) {
    const auto c = RegionColor(static_cast<Region>(r));
    int d = 0;
    for (int k = 0; k < 3; ++k) d += (int(c[k]) - int(rgb[k])) * (int(c[k]) - int(rgb[k]));
    if (d < best_d) { best_d = d; best = r; }
  }
  return static_cast<Region>(best);
}

absl::Status LabelHead(HeadMesh* mesh) {
  namespace t = topo;
  const int nt = mesh->num_triangles();
  const int nv = mesh->num_vertices();
  std::vector<uint8_t> region(nt, kUnassigned);
  FaceFlood flood(*mesh, t::kNumCanonicalTriangles);

  auto merge = [](std::vector<int> a, const std::vector<int>& b) {
    a.insert(a.end(), b.begin(), b.end());
    std::sort(a.begin(), a.end());
    a.erase(std::unique(a.begin(), a.end()), a.end());
    return a;
  };
  const auto inner = merge(Sorted(t::kLipInnerUpper), Sorted(t::kLipInnerLower));
  const auto eye_r = merge(Sorted(t::kEyeRightUpper), Sorted(t::kEyeRightLower));
  const auto eye_l = merge(Sorted(t::kEyeLeftUpper), Sorted(t::kEyeLeftLower));
  const auto brow_r = merge(Sorted(t::kBrowRightUpper), Sorted(t::kBrowRightLower));
  const auto brow_l = merge(Sorted(t::kBrowLeftUpper), Sorted(t::kBrowLeftLower));

  std::set<Edge> w;
  AddChain(t::kLipInnerUpper, &w);
  AddChain(t::kLipInnerLower, &w);
  if (auto s = flood.Fill(flood.SeedInside(inner), w, Region::kMouthInterior, &region); !s.ok()) return s;

  w.clear();
  AddChain(t::kEyeRightUpper, &w);
  AddChain(t::kEyeRightLower, &w);
  if (auto s = flood.Fill(flood.SeedInside(eye_r), w, Region::kEyeRight, &region); !s.ok()) return s;
  w.clear();
  AddChain(t::kEyeLeftUpper, &w);
  AddChain(t::kEyeLeftLower, &w);
  if (auto s = flood.Fill(flood.SeedInside(eye_l), w, Region::kEyeLeft, &region); !s.ok()) return s;

  w.clear();
  AddChain(t::kBrowRightUpper, &w);
  AddChain(t::kBrowRightLower, &w);
  w.insert(MakeEdge(t::kBrowRightUpper.front(), t::kBrowRightLower.front()));
  w.insert(MakeEdge(t::kBrowRightUpper.back(), t::kBrowRightLower.back()));
  if (auto s = flood.Fill(flood.SeedInside(brow_r), w, Region::kBrowRight, &region); !s.ok()) return s;
  w.clear();
  AddChain(t::kBrowLeftUpper, &w);
  AddChain(t::kBrowLeftLower, &w);
  w.insert(MakeEdge(t::kBrowLeftUpper.front(), t::kBrowLeftLower.front()));
  w.insert(MakeEdge(t::kBrowLeftUpper.back(), t::kBrowLeftLower.back()));
  if (auto s = flood.Fill(flood.SeedInside(brow_l), w, Region::kBrowLeft, &region); !s.ok()) return s;

  w.clear();
  AddChain(t::kLipOuterUpper, &w);
  AddChain(t::kLipOuterLower, &w);
  AddChain(t::kLipInnerUpper, &w);
  AddChain(t::kLipInnerLower, &w);
  AddChain(t::kLipCornerRight, &w);
  AddChain(t::kLipCornerLeft, &w);
  if (auto s = flood.Fill(flood.SeedAt(t::kUpperLipMiddle, region), w, Region::kUpperLip, &region); !s.ok()) return s;
  if (auto s = flood.Fill(flood.SeedAt(t::kLowerLipMiddle, region), w, Region::kLowerLip, &region); !s.ok()) return s;

  w.clear();
  AddChain(t::kNoseLowerLoop, &w);
  if (auto s = flood.Fill(flood.SeedAt(t::kNoseLowerInside, region), w, Region::kNose, &region); !s.ok()) return s;

  for (int tri = 0; tri < nt; ++tri) {
    if (region[tri] != kUnassigned) continue;
    Eigen::Vector3f c = Eigen::Vector3f::Zero();
    for (int k = 0; k < 3; ++k) c += mesh->positions.col(mesh->triangles(k, tri)) / 3.f;
    if (mesh->tongue_triangle_begin >= 0 && tri >= mesh->tongue_triangle_begin) {
      region[tri] = static_cast<uint8_t>(Region::kMouthInterior);
    } else if (tri < t::kNumCanonicalTriangles) {
      region[tri] = static_cast<uint8_t>(SkinRule(c));
    } else {
      // Added surface: neck below the jaw and below the ears as far back as the jaw hinge
      // (the skin the jaw drags), scalp above and behind.
      const bool neck = c.y() < -0.065f || (c.y() < 0.f && c.z() > -0.04f);
      region[tri] = static_cast<uint8_t>(neck ? Region::kNeck : Region::kScalp);
    }
  }

  mesh->triangle_region.resize(nt);
  mesh->triangle_part.resize(nt);
  std::vector<std::array<int, kNumRegions>> votes(nv);
  for (auto& v : votes) v.fill(0);
  std::vector<bool> touches_face(nv, false);
  for (int tri = 0; tri < nt; ++tri) {
    const Region r = static_cast<Region>(region[tri]);
    mesh->triangle_region[tri] = r;
    mesh->triangle_part[tri] = PartOfRegion(r);
    if (mesh->tongue_triangle_begin >= 0 && tri >= mesh->tongue_triangle_begin) {
      mesh->triangle_part[tri] = Part::kTongue;
    }
    for (int k = 0; k < 3; ++k) {
      const int v = mesh->triangles(k, tri);
      ++votes[v][static_cast<int>(r)];
      if (mesh->triangle_part[tri] == Part::kFace) touches_face[v] = true;
    }
  }
  mesh->vertex_region.resize(nv);
  mesh->vertex_part.resize(nv);
  for (int v = 0; v < nv; ++v) {
    const int best = static_cast<int>(
        std::max_element(votes[v].begin(), votes[v].end()) - votes[v].begin());
    mesh->vertex_region[v] = static_cast<Region>(best);
    mesh->vertex_part[v] = touches_face[v] ? Part::kFace : PartOfRegion(static_cast<Region>(best));
  }
  for (int tri = std::max(0, mesh->tongue_triangle_begin); mesh->tongue_triangle_begin >= 0 && tri < nt; ++tri) {
    for (int k = 0; k < 3; ++k) mesh->vertex_part[mesh->triangles(k, tri)] = Part::kTongue;
  }

  auto& g = mesh->groups;
  g.clear();
  g["lip_outer_upper"] = Sorted(t::kLipOuterUpper);
  g["lip_outer_lower"] = Sorted(t::kLipOuterLower);
  g["lip_inner_upper"] = Sorted(t::kLipInnerUpper);
  g["lip_inner_lower"] = Sorted(t::kLipInnerLower);
  g["eye_right_upper"] = Sorted(t::kEyeRightUpper);
  g["eye_right_lower"] = Sorted(t::kEyeRightLower);
  g["eye_left_upper"] = Sorted(t::kEyeLeftUpper);
  g["eye_left_lower"] = Sorted(t::kEyeLeftLower);
  g["brow_right"] = brow_r;
  g["brow_left"] = brow_l;
  g["nose_ridge"] = Sorted(t::kNoseRidge);
  g["face_oval"] = Sorted(t::kFaceOval);
  for (int r = 0; r < kNumRegions; ++r) {
    std::vector<int> members;
    for (int v = 0; v < nv; ++v) {
      if (static_cast<int>(mesh->vertex_region[v]) == r) members.push_back(v);
    }
    g[absl::StrCat("region:", RegionName(static_cast<Region>(r)))] = std::move(members);
  }
  for (int p = 0; p < kNumParts; ++p) {
    std::vector<int> members;
    for (int v = 0; v < nv; ++v) {
      if (static_cast<int>(mesh->vertex_part[v]) == p) members.push_back(v);
    }
    g[absl::StrCat("part:", PartName(static_cast<Part>(p)))] = std::move(members);
  }
  return absl::OkStatus();
}

}  // namespace avatar::head

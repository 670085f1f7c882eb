#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <utility>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/head/canonical_mesh.h"
#include "common/head/face_topology.h"
#include "common/head/segmentation_atlas.h"
#include "common/head/template_head.h"

namespace avatar::head {
namespace {

using ::testing::HasSubstr;

constexpr float kMirrorTolM = 1e-5f;

const HeadMesh& Head() {
  static const HeadMesh* mesh = [] {
    auto m = LoadTemplateHead();
    EXPECT_TRUE(m.ok()) << m.status();
    return new HeadMesh(std::move(m).value());
  }();
  return *mesh;
}

TEST(CanonicalMeshTest, FetchedAssetHasMediaPipeTopology) {
  auto path = ResolveCanonicalMeshPath();
  ASSERT_TRUE(path.ok()) << path.status();
  auto mesh = ReadCanonicalFaceMesh(*path);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->positions_cm.cols(), topo::kNumCanonicalVertices);
  EXPECT_EQ(mesh->triangles.cols(), topo::kNumCanonicalTriangles);
  EXPECT_GE(mesh->uvs.minCoeff(), 0.f);
  EXPECT_LE(mesh->uvs.maxCoeff(), 1.f);
  // Nose tip in front (centimetres).
  EXPECT_GT(mesh->positions_cm(2, topo::kNoseTip), 7.f);
}

TEST(CanonicalMeshTest, TopologyChainsAreMeshEdges) {
  const HeadMesh& m = Head();
  std::set<std::pair<int, int>> edges;
  for (int t = 0; t < topo::kNumCanonicalTriangles; ++t) {
    for (int k = 0; k < 3; ++k) {
      int a = m.triangles(k, t), b = m.triangles((k + 1) % 3, t);
      edges.insert({std::min(a, b), std::max(a, b)});
    }
  }
  auto check = [&](const auto& chain, const char* name) {
    for (size_t i = 0; i + 1 < chain.size(); ++i) {
      const int a = chain[i], b = chain[i + 1];
      EXPECT_TRUE(edges.count({std::min(a, b), std::max(a, b)})) << name << " " << a << "-" << b;
    }
  };
  check(topo::kLipOuterUpper, "outer upper lip");
  check(topo::kLipOuterLower, "outer lower lip");
  check(topo::kLipInnerUpper, "inner upper lip");
  check(topo::kLipInnerLower, "inner lower lip");
  check(topo::kEyeLeftUpper, "eye");
  check(topo::kEyeLeftLower, "eye");
  check(topo::kEyeRightUpper, "eye");
  check(topo::kEyeRightLower, "eye");
  check(topo::kBrowLeftUpper, "brow");
  check(topo::kBrowRightLower, "brow");
  check(topo::kNoseRidge, "ridge");
  check(topo::kNoseLowerLoop, "nose");
  check(topo::kFaceOval, "oval");
}

TEST(TemplateHeadTest, ClosedHeadIsWatertightAndOutward) {
  const HeadMesh& m = Head();
  // After welding seam duplicates, every directed edge must appear exactly once and its
  // reverse exactly once: closed, consistently oriented, no holes (neck capped).
  std::map<std::pair<int, int>, int> directed;
  for (int t = 0; t < m.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) {
      ++directed[{m.weld[m.triangles(k, t)], m.weld[m.triangles((k + 1) % 3, t)]}];
    }
  }
  int bad = 0;
  for (const auto& [e, n] : directed) {
    auto rev = directed.find({e.second, e.first});
    if (n != 1 || rev == directed.end() || rev->second != 1) ++bad;
  }
  EXPECT_EQ(bad, 0);
  // Positive signed volume = outward normals; a head plus neck is a few litres.
  double volume_m3 = 0.0;
  for (int t = 0; t < m.num_triangles(); ++t) {
    const Eigen::Vector3d a = m.positions.col(m.triangles(0, t)).cast<double>();
    const Eigen::Vector3d b = m.positions.col(m.triangles(1, t)).cast<double>();
    const Eigen::Vector3d c = m.positions.col(m.triangles(2, t)).cast<double>();
    volume_m3 += a.dot(b.cross(c)) / 6.0;
  }
  EXPECT_GT(volume_m3, 0.003);
  EXPECT_LT(volume_m3, 0.008);
}

TEST(TemplateHeadTest, FrameIsMetresYUpFacingPlusZ) {
  const HeadMesh& m = Head();
  const Eigen::Vector3f nose = m.positions.col(topo::kNoseTip);
  const Eigen::Vector3f chin = m.positions.col(topo::kChin);
  const Eigen::Vector3f brow = m.positions.col(topo::kForeheadTop);
  EXPECT_GT(brow.y(), chin.y());
  EXPECT_NEAR(nose.z(), m.positions.row(2).maxCoeff(), 1e-6);  // nose is the front-most point
  // Subject's left eye (MediaPipe 263) at +X.
  EXPECT_GT(m.positions(0, 263), 0.f);
  const Eigen::Vector3f lo = m.positions.rowwise().minCoeff();
  const Eigen::Vector3f hi = m.positions.rowwise().maxCoeff();
  EXPECT_NEAR(hi.x() - lo.x(), 0.17, 0.03);  // head breadth incl. ears
  EXPECT_NEAR(hi.z() - lo.z(), 0.21, 0.03);  // nose tip to back of head
  EXPECT_GT(hi.y(), 0.11);                   // top of the head above the hairline
  EXPECT_LT(lo.y(), -0.15);                  // neck
}

TEST(TemplateHeadTest, MirrorMapIsAnInvolutionOnMirroredPositions) {
  const HeadMesh& m = Head();
  ASSERT_EQ(static_cast<int>(m.mirror.size()), m.num_vertices());
  for (int v = 0; v < m.num_vertices(); ++v) {
    const int w = m.mirror[v];
    ASSERT_EQ(m.weld[m.mirror[w]], m.weld[v]) << v;
    const Eigen::Vector3f q(-m.positions(0, w), m.positions(1, w), m.positions(2, w));
    ASSERT_LT((m.positions.col(v) - q).norm(), kMirrorTolM) << v;
  }
}

TEST(TemplateHeadTest, UvAtlasRegionsDoNotOverlap) {
  const HeadMesh& m = Head();
  // Rasterise every triangle's UV footprint (texel centres) by owner; no texel may be covered
  // by both a face triangle and an added (scalp/neck) triangle.
  constexpr int kRes = 512;
  std::vector<uint8_t> owner(kRes * kRes, 0);
  int clashes = 0;
  for (int t = 0; t < m.num_triangles(); ++t) {
    const uint8_t who = t < topo::kNumCanonicalTriangles ? 1 : 2;
    Eigen::Vector2f p[3];
    for (int k = 0; k < 3; ++k) p[k] = m.uvs.col(m.triangles(k, t)) * kRes;
    const float area = (p[1] - p[0]).x() * (p[2] - p[0]).y() - (p[2] - p[0]).x() * (p[1] - p[0]).y();
    if (std::abs(area) < 1e-9f) continue;
    const int x0 = std::max(0, int(std::floor(std::min({p[0].x(), p[1].x(), p[2].x()}))));
    const int x1 = std::min(kRes - 1, int(std::ceil(std::max({p[0].x(), p[1].x(), p[2].x()}))));
    const int y0 = std::max(0, int(std::floor(std::min({p[0].y(), p[1].y(), p[2].y()}))));
    const int y1 = std::min(kRes - 1, int(std::ceil(std::max({p[0].y(), p[1].y(), p[2].y()}))));
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        const Eigen::Vector2f c(x + 0.5f, y + 0.5f);
        float w[3];
        for (int k = 0; k < 3; ++k) {
          const Eigen::Vector2f a = p[(k + 1) % 3] - c, b = p[(k + 2) % 3] - c;
          w[k] = (a.x() * b.y() - b.x() * a.y()) / area;
        }
        if (w[0] < 0 || w[1] < 0 || w[2] < 0) continue;
        uint8_t& o = owner[y * kRes + x];
        if (o != 0 && o != who) ++clashes;
        o = who;
      }
    }
  }
  EXPECT_EQ(clashes, 0);
  EXPECT_GE(m.uvs.minCoeff(), 0.f);
  EXPECT_LE(m.uvs.maxCoeff(), 1.f);
}

// The two triangles on edge (a, b) of the canonical face + closing surface.
std::vector<int> TrianglesOnEdge(const HeadMesh& m, int a, int b) {
  std::vector<int> out;
  for (int t = 0; t < m.num_triangles(); ++t) {
    int hits = 0;
    for (int k = 0; k < 3; ++k) {
      const int v = m.weld[m.triangles(k, t)];
      hits += (v == a || v == b);
    }
    if (hits == 2) out.push_back(t);
  }
  return out;
}

template <typename Chain>
void ExpectBoundary(const HeadMesh& m, const Chain& chain, Region inside, const char* name) {
  for (size_t i = 0; i + 1 < chain.size(); ++i) {
    const auto tris = TrianglesOnEdge(m, chain[i], chain[i + 1]);
    ASSERT_EQ(tris.size(), 2u) << name;
    const Region r0 = m.triangle_region[tris[0]], r1 = m.triangle_region[tris[1]];
    EXPECT_NE(r0, r1) << name << " edge " << chain[i] << "-" << chain[i + 1];
    EXPECT_TRUE(r0 == inside || r1 == inside) << name << " edge " << chain[i] << "-" << chain[i + 1];
  }
}

TEST(SegmentationTest, TrackedCurvesAreRegionBoundaries) {
  const HeadMesh& m = Head();
  ExpectBoundary(m, topo::kLipOuterUpper, Region::kUpperLip, "outer upper lip");
  ExpectBoundary(m, topo::kLipOuterLower, Region::kLowerLip, "outer lower lip");
  ExpectBoundary(m, topo::kLipInnerUpper, Region::kMouthInterior, "inner upper lip");
  ExpectBoundary(m, topo::kLipInnerLower, Region::kMouthInterior, "inner lower lip");
  ExpectBoundary(m, topo::kEyeLeftUpper, Region::kEyeLeft, "left upper lid");
  ExpectBoundary(m, topo::kEyeLeftLower, Region::kEyeLeft, "left lower lid");
  ExpectBoundary(m, topo::kEyeRightUpper, Region::kEyeRight, "right upper lid");
  ExpectBoundary(m, topo::kEyeRightLower, Region::kEyeRight, "right lower lid");
  ExpectBoundary(m, topo::kBrowLeftUpper, Region::kBrowLeft, "left brow");
  ExpectBoundary(m, topo::kBrowLeftLower, Region::kBrowLeft, "left brow");
  ExpectBoundary(m, topo::kBrowRightUpper, Region::kBrowRight, "right brow");
  ExpectBoundary(m, topo::kBrowRightLower, Region::kBrowRight, "right brow");
  // Lower nose outline from ala to ala through the subnasale.
  const std::array<int, 7> nose_base = {64, 98, 97, 2, 326, 327, 294};
  ExpectBoundary(m, nose_base, Region::kNose, "nose base");
  // Face outline: face on one side, scalp or neck on the other; below the ears it is the jaw
  // line against the neck.
  for (size_t i = 0; i + 1 < topo::kFaceOval.size(); ++i) {
    const auto tris = TrianglesOnEdge(m, topo::kFaceOval[i], topo::kFaceOval[i + 1]);
    ASSERT_EQ(tris.size(), 2u);
    const int outside = tris[0] >= topo::kNumCanonicalTriangles ? tris[0] : tris[1];
    const int inside = tris[0] >= topo::kNumCanonicalTriangles ? tris[1] : tris[0];
    EXPECT_LT(inside, topo::kNumCanonicalTriangles);
    const Region out = m.triangle_region[outside];
    EXPECT_TRUE(out == Region::kScalp || out == Region::kNeck);
  }
  const std::array<int, 9> chin_jaw = {58, 172, 136, 150, 149, 176, 148, 152, 377};
  for (size_t i = 0; i + 1 < chin_jaw.size(); ++i) {
    const auto tris = TrianglesOnEdge(m, chin_jaw[i], chin_jaw[i + 1]);
    const int outside = std::max(tris[0], tris[1]);
    EXPECT_EQ(m.triangle_region[outside], Region::kNeck) << chin_jaw[i];
  }
}

TEST(SegmentationTest, RegionsAreMirrorSymmetric) {
  const HeadMesh& m = Head();
  auto mirror_region = [](Region r) {
    switch (r) {
      case Region::kBrowLeft: return Region::kBrowRight;
      case Region::kBrowRight: return Region::kBrowLeft;
      case Region::kUpperLidLeft: return Region::kUpperLidRight;
      case Region::kUpperLidRight: return Region::kUpperLidLeft;
      case Region::kEyeLeft: return Region::kEyeRight;
      case Region::kEyeRight: return Region::kEyeLeft;
      case Region::kCheekLeft: return Region::kCheekRight;
      case Region::kCheekRight: return Region::kCheekLeft;
      default: return r;
    }
  };
  int counts[kNumRegions] = {0};
  for (Region r : m.triangle_region) ++counts[static_cast<int>(r)];
  for (int r = 0; r < kNumRegions; ++r) {
    EXPECT_GT(counts[r], 0) << RegionName(static_cast<Region>(r));
    EXPECT_EQ(counts[r], counts[static_cast<int>(mirror_region(static_cast<Region>(r)))])
        << RegionName(static_cast<Region>(r));
  }
}

TEST(SegmentationTest, ColoursAreDistinctAndInvertible) {
  for (int a = 0; a < kNumRegions; ++a) {
    const auto ca = RegionColor(static_cast<Region>(a));
    EXPECT_EQ(NearestRegion(ca), static_cast<Region>(a));
    EXPECT_FALSE(ca[0] == 0 && ca[1] == 0 && ca[2] == 0) << "black is the background";
    for (int b = a + 1; b < kNumRegions; ++b) {
      const auto cb = RegionColor(static_cast<Region>(b));
      double d2 = 0;
      for (int k = 0; k < 3; ++k) d2 += (double(ca[k]) - cb[k]) * (double(ca[k]) - cb[k]);
      EXPECT_GE(std::sqrt(d2), kMinSegColourDistance) << a << " " << b;
    }
  }
}

TEST(SegmentationTest, PartsAndGroups) {
  const HeadMesh& m = Head();
  ASSERT_EQ(static_cast<int>(m.vertex_part.size()), m.num_vertices());
  EXPECT_EQ(m.vertex_part[topo::kNoseTip], Part::kFace);
  int back = 0;
  m.positions.row(2).minCoeff(&back);
  EXPECT_EQ(m.vertex_part[back], Part::kScalp);  // back of the head
  int tongue_vertices = 0;
  for (Part p : m.vertex_part) tongue_vertices += p == Part::kTongue;
  EXPECT_GT(tongue_vertices, 50);
  for (const char* g : {"lip_outer_upper", "eye_left_upper", "brow_right", "face_oval",
                        "region:nose", "part:neck", "part:scalp"}) {
    ASSERT_TRUE(m.groups.count(g)) << g;
    EXPECT_FALSE(m.groups.at(g).empty()) << g;
  }
}

TEST(SegmentationTest, AtlasPaintsEachTriangleWithItsRegionColour) {
  const HeadMesh& m = Head();
  constexpr int kSize = 512;
  auto atlas = SegmentationAtlas(m, kSize);
  ASSERT_TRUE(atlas.ok()) << atlas.status();
  ASSERT_EQ(atlas->rgb.size(), size_t(kSize) * kSize * 3);
  int checked = 0, matched = 0;
  for (int t = 0; t < m.num_triangles(); t += 7) {
    const Eigen::Vector2f c =
        (m.uvs.col(m.triangles(0, t)) + m.uvs.col(m.triangles(1, t)) + m.uvs.col(m.triangles(2, t))) / 3.f;
    const int x = std::min(kSize - 1, int(c.x() * kSize)), y = std::min(kSize - 1, int(c.y() * kSize));
    const uint8_t* px = &atlas->rgb[(size_t(y) * kSize + x) * 3];
    if (m.triangle_part[t] == Part::kTongue) continue;  // both tongue halves share texels
    ++checked;
    matched += NearestRegion({px[0], px[1], px[2]}) == m.triangle_region[t];
  }
  // Centroids of slivers can land in a neighbour's texel; nearly all must match.
  EXPECT_GT(matched, 0.95 * checked);
  const uint8_t* corner = &atlas->rgb[(size_t(kSize - 1) * kSize) * 3];  // bottom-left: unused
  EXPECT_EQ(corner[0] + corner[1] + corner[2], 0);
  auto bad = SegmentationAtlas(m, 8);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("atlas size"));
}

TEST(TemplateHeadTest, BadOptionsAreRejected) {
  TemplateOptions options;
  options.skull.rings = 2;
  auto m = LoadTemplateHead(options);
  ASSERT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr("rings"));

  TemplateOptions missing;
  missing.canonical_mesh_path = "/nonexistent/mesh.binarypb";
  auto m2 = LoadTemplateHead(missing);
  ASSERT_EQ(m2.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(m2.status().message(), HasSubstr("fetch_assets"));
}

TEST(TemplateHeadTest, WrongTopologyIsRejected) {
  CanonicalFaceMesh tiny;
  tiny.positions_cm = Eigen::Matrix3Xf::Zero(3, 3);
  tiny.uvs = Eigen::Matrix2Xf::Zero(2, 3);
  tiny.triangles = Eigen::Matrix3Xi::Zero(3, 1);
  auto m = BuildTemplateHead(tiny);
  ASSERT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr("468"));
}

}  // namespace
}  // namespace avatar::head

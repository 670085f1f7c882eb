#include "common/head/proto_wire.h"

#include <cstring>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/head/canonical_mesh.h"

namespace avatar::head {
namespace {

using ::testing::HasSubstr;

void PutVarint(uint64_t v, std::string* out) {
  while (v >= 0x80) {
    out->push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<char>(v));
}
void PutKey(int field, int type, std::string* out) { PutVarint((field << 3) | type, out); }
void PutFloat(float f, std::string* out) {
  char b[4];
  std::memcpy(b, &f, 4);
  out->append(b, 4);
}

// A Mesh3d with one triangle, vertex/index buffers packed or one-field-per-value.
std::string TriangleMesh3d(bool packed) {
  const float vb[15] = {0, 0, 0, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1};
  std::string mesh;
  PutKey(1, 0, &mesh);
  PutVarint(0, &mesh);
  if (packed) {
    std::string floats;
    for (float f : vb) PutFloat(f, &floats);
    PutKey(3, 2, &mesh);
    PutVarint(floats.size(), &mesh);
    mesh += floats;
    std::string idx;
    for (int i : {0, 1, 2}) PutVarint(i, &idx);
    PutKey(4, 2, &mesh);
    PutVarint(idx.size(), &mesh);
    mesh += idx;
  } else {
    for (float f : vb) {
      PutKey(3, 5, &mesh);
      PutFloat(f, &mesh);
    }
    for (int i : {0, 1, 2}) {
      PutKey(4, 0, &mesh);
      PutVarint(i, &mesh);
    }
  }
  std::string top;
  PutKey(1, 2, &top);
  PutVarint(mesh.size(), &top);
  top += mesh;
  return top;
}

TEST(ProtoWireTest, PackedAndUnpackedBuffersParseAlike) {
  for (bool packed : {false, true}) {
    auto mesh = ParseGeometryPipelineMetadata(TriangleMesh3d(packed));
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    ASSERT_EQ(mesh->positions_cm.cols(), 3);
    EXPECT_FLOAT_EQ(mesh->positions_cm(1, 1), 0.f);
    EXPECT_FLOAT_EQ(mesh->positions_cm(0, 1), 1.f);
    EXPECT_FLOAT_EQ(mesh->uvs(1, 2), 1.f);
    EXPECT_EQ(mesh->triangles(2, 0), 2);
  }
}

TEST(ProtoWireTest, TruncatedInputIsInvalidArgument) {
  std::string data = TriangleMesh3d(true);
  data.resize(data.size() - 3);
  auto mesh = ParseGeometryPipelineMetadata(data);
  ASSERT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(mesh.status().message(), HasSubstr("past end of data"));
}

TEST(ProtoWireTest, OutOfRangeIndexIsRejected) {
  std::string mesh;
  for (int i = 0; i < 5; ++i) { PutKey(3, 5, &mesh); PutFloat(0.f, &mesh); }
  for (int i : {0, 0, 7}) { PutKey(4, 0, &mesh); PutVarint(i, &mesh); }
  std::string top;
  PutKey(1, 2, &top);
  PutVarint(mesh.size(), &top);
  top += mesh;
  auto parsed = ParseGeometryPipelineMetadata(top);
  ASSERT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(parsed.status().message(), HasSubstr("index 7 out of range"));
}

TEST(ProtoWireTest, MissingMeshIsReported) {
  std::string top;
  PutKey(3, 0, &top);
  PutVarint(1, &top);
  auto parsed = ParseGeometryPipelineMetadata(top);
  ASSERT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(parsed.status().message(), HasSubstr("no canonical_mesh"));
}

TEST(ProtoWireTest, MissingFileIsNotFoundWithFetchHint) {
  auto parsed = ReadCanonicalFaceMesh("/nonexistent/geometry.binarypb");
  ASSERT_EQ(parsed.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(parsed.status().message(), HasSubstr("scripts/fetch_assets"));
}

}  // namespace
}  // namespace avatar::head

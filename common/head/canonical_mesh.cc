#include "common/head/canonical_mesh.h"

#include <fstream>
#include <sstream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/head/proto_wire.h"
#include "common/util/status_macros.h"

namespace avatar::head {
namespace {

constexpr uint32_t kCanonicalMeshField = 1;
constexpr uint32_t kVertexTypeField = 1;
constexpr uint32_t kPrimitiveTypeField = 2;
constexpr uint32_t kVertexBufferField = 3;
constexpr uint32_t kIndexBufferField = 4;
constexpr int kFloatsPerVertex = 5;  // VERTEX_PT: x, y, z, u, v

absl::StatusOr<CanonicalFaceMesh> ParseMesh3d(absl::string_view bytes) {
  std::vector<float> vb;
  std::vector<uint32_t> ib;
  WireReader reader(bytes);
  WireField f;
  while (reader.Next(&f)) {
    switch (f.number) {
      case kVertexTypeField:
      case kPrimitiveTypeField:
        if (f.type != WireType::kVarint || f.value != 0) {
          return absl::InvalidArgumentError(absl::StrCat(
              "canonical mesh: unsupported ", f.number == 1 ? "vertex" : "primitive",
              " type ", f.value, " (only VERTEX_PT triangles)"));
        }
        break;
      case kVertexBufferField:
        RETURN_IF_ERROR(AppendFloats(f, &vb));
        break;
      case kIndexBufferField:
        RETURN_IF_ERROR(AppendUint32s(f, &ib));
        break;
      default:
        break;
    }
  }
  RETURN_IF_ERROR(reader.status());
  if (vb.empty() || vb.size() % kFloatsPerVertex != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "canonical mesh: vertex buffer has ", vb.size(), " floats, not a multiple of 5"));
  }
  if (ib.empty() || ib.size() % 3 != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("canonical mesh: index buffer has ", ib.size(), " entries"));
  }
  const int n = static_cast<int>(vb.size() / kFloatsPerVertex);
  CanonicalFaceMesh mesh;
  mesh.positions_cm.resize(3, n);
  mesh.uvs.resize(2, n);
  for (int i = 0; i < n; ++i) {
    const float* p = &vb[static_cast<size_t>(i) * kFloatsPerVertex];
    mesh.positions_cm.col(i) << p[0], p[1], p[2];
    mesh.uvs.col(i) << p[3], p[4];
  }
  const int t = static_cast<int>(ib.size() / 3);
  mesh.triangles.resize(3, t);
  for (int i = 0; i < t; ++i) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t idx = ib[static_cast<size_t>(i) * 3 + k];
      if (idx >= static_cast<uint32_t>(n)) {
        return absl::InvalidArgumentError(
            absl::StrCat("canonical mesh: index ", idx, " out of range (", n, " vertices)"));
      }
      mesh.triangles(k, i) = static_cast<int>(idx);
    }
  }
  return mesh;
}

}  // namespace

absl::StatusOr<CanonicalFaceMesh> ParseGeometryPipelineMetadata(absl::string_view bytes) {
  WireReader reader(bytes);
  WireField f;
  absl::string_view mesh_bytes;
  bool found = false;
  while (reader.Next(&f)) {
    if (f.number == kCanonicalMeshField && f.type == WireType::kLengthDelimited) {
      mesh_bytes = f.bytes;
      found = true;
    }
  }
  RETURN_IF_ERROR(reader.status());
  if (!found) {
    return absl::InvalidArgumentError(
        "geometry metadata has no canonical_mesh (field 1): not a "
        "geometry_pipeline_metadata_landmarks.binarypb file?");
  }
  return ParseMesh3d(mesh_bytes);
}

absl::StatusOr<CanonicalFaceMesh> ReadCanonicalFaceMesh(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(
        "cannot open canonical face mesh '", path,
        "': run scripts/fetch_assets (or set AVATAR_ASSETS_DIR to the folder holding "
        "geometry_pipeline_metadata_landmarks.binarypb)"));
  }
  std::stringstream ss;
  ss << in.rdbuf();
  auto mesh = ParseGeometryPipelineMetadata(ss.str());
  if (!mesh.ok()) return Annotate(mesh.status(), path);
  return mesh;
}

}  // namespace avatar::head

// Reads MediaPipe's canonical face mesh from geometry_pipeline_metadata_landmarks.binarypb
// (face_geometry GeometryPipelineMetadata) with the wire reader: no generated protos.
#ifndef AVATAR_COMMON_HEAD_CANONICAL_MESH_H_
#define AVATAR_COMMON_HEAD_CANONICAL_MESH_H_

#include <string>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace avatar::head {

// The mesh as stored: centimetres, MediaPipe's canonical frame (Y up, +Z out of the face, +X
// the subject's left), UV with v down (0 at the top of the face).
struct CanonicalFaceMesh {
  Eigen::Matrix3Xf positions_cm;
  Eigen::Matrix2Xf uvs;
  Eigen::Matrix3Xi triangles;
};

// Field numbers (mediapipe/modules/face_geometry/protos/*.proto):
//   GeometryPipelineMetadata { Mesh3d canonical_mesh = 1; ... }
//   Mesh3d { VertexType vertex_type = 1 (VERTEX_PT = 0); PrimitiveType primitive_type = 2
//            (TRIANGLE = 0); repeated float vertex_buffer = 3 (x,y,z,u,v per vertex);
//            repeated uint32 index_buffer = 4; }
// Packed and unpacked encodings are both accepted.
absl::StatusOr<CanonicalFaceMesh> ParseGeometryPipelineMetadata(absl::string_view bytes);

// Reads and parses the file. NOT_FOUND when it does not exist (message says to run
// scripts/fetch_assets).
absl::StatusOr<CanonicalFaceMesh> ReadCanonicalFaceMesh(const std::string& path);

}  // namespace avatar::head

#endif  // AVATAR_COMMON_HEAD_CANONICAL_MESH_H_

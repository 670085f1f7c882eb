// The personalised head a CreateAvatar job builds: the template topology with the
// geometry stage's fitted vertex positions, stored as a small binary object
// ("AVHD" magic, version, vertex count, then 3 x V little-endian float32, x y z per vertex).
#ifndef AVATAR_SERVICES_APPEARANCE_AVATAR_HEAD_H_
#define AVATAR_SERVICES_APPEARANCE_AVATAR_HEAD_H_

#include <string>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"
#include "common/objstore/object_store.h"
#include "services/stage/stage.h"

namespace avatar {

std::string SerializeHeadPositions(const Eigen::Matrix3Xf& positions);
// DATA_LOSS for a malformed object or a vertex count other than expected_vertices.
absl::StatusOr<Eigen::Matrix3Xf> ParseHeadPositions(const std::string& bytes,
                                                    int expected_vertices);

// The template head with the job's personalised positions (input "geometry.positions")
// applied; the plain template when the job has no geometry stage output.
absl::StatusOr<head::HeadMesh> LoadJobHead(const StageContext& ctx);

}  // namespace avatar

#endif  // AVATAR_SERVICES_APPEARANCE_AVATAR_HEAD_H_

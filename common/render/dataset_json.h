// Pieces shared by the synthetic datasets (render/turntable_dataset.h,
// motion/segset_dataset.h): manifest JSON for cameras and projected landmarks with their
// head-frame points, sample keys under the dataset prefix, and reading a sample's images.
#ifndef AVATAR_COMMON_RENDER_DATASET_JSON_H_
#define AVATAR_COMMON_RENDER_DATASET_JSON_H_

#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/objstore/object_store.h"
#include "common/render/camera.h"
#include "common/render/image.h"
#include "common/render/renderer.h"

namespace avatar::render {

// "<prefix>/<rel>".
std::string JoinKey(absl::string_view prefix, absl::string_view rel);

// {width, height, fx, fy, cx, cy, near_m, cam_from_head: {rotation (row-major), translation}}.
nlohmann::json CameraToJson(const Camera& camera);
// Throws nlohmann::json::exception on a missing or mistyped field (callers turn it into
// DATA_LOSS naming the manifest).
Camera CameraFromJson(const nlohmann::json& j);

// One entry per landmark: {x, y, depth, visible, in_front[, head: [x, y, z]]}; head points are
// written for the first landmarks_head.size() landmarks.
nlohmann::json LandmarksToJson(const std::vector<ProjectedLandmark>& landmarks,
                               const std::vector<Eigen::Vector3f>& landmarks_head);
// Appends what LandmarksToJson wrote; throws like CameraFromJson.
void LandmarksFromJson(const nlohmann::json& j, std::vector<ProjectedLandmark>* landmarks,
                       std::vector<Eigen::Vector3f>* landmarks_head);

// <prefix>/manifest.json parsed, with its "format" checked: NOT_FOUND when absent (an
// incomplete dataset), DATA_LOSS when it is not JSON or has another format.
// `what` names the dataset kind in errors ("turntable": "... is not a valid turntable
// manifest").
absl::StatusOr<nlohmann::json> ReadManifestJson(ObjectStore* store, absl::string_view prefix,
                                                absl::string_view format, absl::string_view what);

// A sample's PNG read from the store and decoded (float channels in [0, 1] / 8-bit grey),
// DATA_LOSS unless its size is the camera's; errors name the key.
absl::StatusOr<ImageF> ReadSampleImage(ObjectStore* store, const std::string& key,
                                       const Camera& camera);
absl::StatusOr<ImageU8> ReadSampleLabels(ObjectStore* store, const std::string& key,
                                         const Camera& camera);

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_DATASET_JSON_H_

// JSON pieces shared by the synthetic datasets' manifests (render/turntable_dataset.h,
// motion/segset_dataset.h): cameras, projected landmarks with their head-frame points, and
// the object keys of a sample relative to the dataset prefix.
#ifndef AVATAR_COMMON_RENDER_DATASET_JSON_H_
#define AVATAR_COMMON_RENDER_DATASET_JSON_H_

#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "absl/strings/string_view.h"
#include "common/render/camera.h"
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

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_DATASET_JSON_H_

// Runs the Khronos glTF-Validator (node + the npm package pinned by scripts/fetch_assets) on a
// file and returns its JSON report. For tests and evaluation tools; the product never needs
// node at run time.
#ifndef AVATAR_COMMON_GLTF_GLTF_VALIDATOR_H_
#define AVATAR_COMMON_GLTF_GLTF_VALIDATOR_H_

#include <string>

#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"

namespace avatar::gltf {

// FAILED_PRECONDITION (saying what to install) when node or the validator package is
// missing; INTERNAL when the validator fails or prints something that is not JSON.
absl::StatusOr<nlohmann::json> RunGltfValidator(const std::string& file);

}  // namespace avatar::gltf

#endif  // AVATAR_COMMON_GLTF_GLTF_VALIDATOR_H_

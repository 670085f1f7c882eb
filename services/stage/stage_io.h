// Object-store helpers every stage uses: PNG/JSON objects in and out, with errors that
// name the key. No RPC code.
#ifndef AVATAR_SERVICES_STAGE_STAGE_IO_H_
#define AVATAR_SERVICES_STAGE_STAGE_IO_H_

#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/objstore/object_store.h"

namespace avatar {

// Encodes `image` (8- or 16-bit, 1/3/4 channels) as PNG and stores it at key.
absl::Status PutPng(ObjectStore* store, const std::string& key, const cv::Mat& image);
// Reads and decodes an image object (cv::IMREAD_* flags). DATA_LOSS when undecodable.
absl::StatusOr<cv::Mat> GetImage(ObjectStore* store, const std::string& key,
                                 int flags = 1 /* cv::IMREAD_COLOR */);
// Decodes image bytes read elsewhere; key only names the object in the error.
absl::StatusOr<cv::Mat> DecodeImage(const std::string& bytes, const std::string& key,
                                    int flags = 1 /* cv::IMREAD_COLOR */);
// Reads and parses a JSON object; DATA_LOSS when it is not JSON.
absl::StatusOr<nlohmann::json> GetJson(ObjectStore* store, const std::string& key);
absl::Status PutJson(ObjectStore* store, const std::string& key, const nlohmann::json& value);

}  // namespace avatar

#endif  // AVATAR_SERVICES_STAGE_STAGE_IO_H_

#include "services/stage/stage_io.h"

#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"

namespace avatar {

absl::Status PutPng(ObjectStore* store, const std::string& key, const cv::Mat& image) {
  std::vector<uchar> png;
  try {
    if (image.empty() || !cv::imencode(".png", image, png)) {
      return absl::InternalError(absl::StrCat("PNG encoding failed for ", key));
    }
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("PNG encoding failed for ", key, ": ", e.what()));
  }
  return store->Put(key, absl::string_view(reinterpret_cast<const char*>(png.data()), png.size()))
      .status();
}

absl::StatusOr<cv::Mat> DecodeImage(const std::string& bytes, const std::string& key, int flags) {
  cv::Mat m;
  try {
    m = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U,
                             const_cast<char*>(bytes.data())),
                     flags);
  } catch (const cv::Exception& e) {
    return absl::DataLossError(absl::StrCat("cannot decode image ", key, ": ", e.what()));
  }
  if (m.empty()) return absl::DataLossError(absl::StrCat("cannot decode image ", key));
  return m;
}

absl::StatusOr<cv::Mat> GetImage(ObjectStore* store, const std::string& key, int flags) {
  ASSIGN_OR_RETURN(std::string bytes, store->Get(key));
  return DecodeImage(bytes, key, flags);
}

absl::StatusOr<nlohmann::json> GetJson(ObjectStore* store, const std::string& key) {
  ASSIGN_OR_RETURN(std::string text, store->Get(key));
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded()) return absl::DataLossError(absl::StrCat(key, " is not valid JSON"));
  return j;
}

absl::Status PutJson(ObjectStore* store, const std::string& key, const nlohmann::json& value) {
  return store->Put(key, value.dump(1)).status();
}

}  // namespace avatar

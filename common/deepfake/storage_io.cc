// Torch-free parts of trainer.h: decoding image blobs and whole-object store I/O.
#include <algorithm>

#include "absl/strings/str_cat.h"
#include "common/deepfake/trainer.h"
#include "opencv2/imgcodecs.hpp"

namespace avatar::deepfake {
namespace {

absl::Status DecodeAll(const std::vector<std::string>& blobs, int flags, absl::string_view what,
                       std::vector<cv::Mat>* out) {
  out->clear();
  out->reserve(blobs.size());
  for (size_t i = 0; i < blobs.size(); ++i) {
    cv::Mat m;
    try {
      const cv::Mat raw(1, static_cast<int>(blobs[i].size()), CV_8UC1,
                        const_cast<char*>(blobs[i].data()));
      if (!blobs[i].empty()) m = cv::imdecode(raw, flags);
    } catch (const cv::Exception& e) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, "[", i, "] does not decode as an image: ", e.what()));
    }
    if (m.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          what, "[", i, "] (", blobs[i].size(), " bytes) does not decode as an image"));
    }
    out->push_back(std::move(m));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<TrainingData> DecodeTrainingData(const std::vector<std::string>& a_blobs,
                                                const std::vector<std::string>& b_blobs,
                                                const std::vector<std::string>& mask_a_blobs,
                                                const std::vector<std::string>& mask_b_blobs) {
  TrainingData d;
  if (absl::Status s = DecodeAll(a_blobs, cv::IMREAD_COLOR, "a", &d.a); !s.ok()) return s;
  if (absl::Status s = DecodeAll(b_blobs, cv::IMREAD_COLOR, "b", &d.b); !s.ok()) return s;
  if (absl::Status s = DecodeAll(mask_a_blobs, cv::IMREAD_GRAYSCALE, "mask_a", &d.mask_a);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = DecodeAll(mask_b_blobs, cv::IMREAD_GRAYSCALE, "mask_b", &d.mask_b);
      !s.ok()) {
    return s;
  }
  return d;
}

absl::StatusOr<std::string> ReadObject(ObjectStore& store, absl::string_view key) {
  absl::StatusOr<std::unique_ptr<ObjectReader>> reader = store.NewReader(key);
  if (!reader.ok()) return reader.status();
  std::string all, chunk;
  all.reserve(static_cast<size_t>(std::max<int64_t>(0, (*reader)->info().size)));
  while (true) {
    if (absl::Status s = (*reader)->Read(4 << 20, &chunk); !s.ok()) return s;
    if (chunk.empty()) break;
    all += chunk;
  }
  return all;
}

absl::Status WriteObject(ObjectStore& store, absl::string_view key, absl::string_view data) {
  absl::StatusOr<std::unique_ptr<ObjectWriter>> writer = store.NewWriter(key);
  if (!writer.ok()) return writer.status();
  constexpr size_t kChunk = 4 << 20;
  for (size_t off = 0; off < data.size(); off += kChunk) {
    if (absl::Status s = (*writer)->Append(data.substr(off, kChunk)); !s.ok()) return s;
  }
  return (*writer)->Commit().status();
}

}  // namespace avatar::deepfake

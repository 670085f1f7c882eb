// Test-only in-memory ObjectStore for the deepfake tests (header-only), so they do not
// depend on the objstore library's build. Implements only what the trainer uses fully
// (writers, readers, Stat, Delete); List returns everything under the prefix in one page.
#ifndef AVATAR_COMMON_DEEPFAKE_TEST_STORE_H_
#define AVATAR_COMMON_DEEPFAKE_TEST_STORE_H_

#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/match.h"
#include "absl/time/clock.h"
#include "common/objstore/object_store.h"

namespace avatar::deepfake::testing {

class TestStore : public ObjectStore {
 public:
  struct Shared {
    std::mutex mu;
    std::map<std::string, std::pair<std::string, ObjectInfo>> objects;
    int64_t generation = 0;
    int64_t commits = 0;
  };

  absl::StatusOr<std::unique_ptr<ObjectWriter>> NewWriter(absl::string_view key,
                                                          const WriteOptions&) override {
    return std::unique_ptr<ObjectWriter>(new Writer(shared_, std::string(key)));
  }
  absl::StatusOr<std::unique_ptr<ObjectReader>> NewReader(absl::string_view key,
                                                          ByteRange range) override {
    std::lock_guard<std::mutex> lock(shared_->mu);
    auto it = shared_->objects.find(std::string(key));
    if (it == shared_->objects.end()) return absl::NotFoundError(absl::StrCat(key));
    const std::string& data = it->second.first;
    if (range.offset > static_cast<int64_t>(data.size())) return absl::OutOfRangeError("range");
    std::string part = data.substr(range.offset, range.length < 0 ? std::string::npos
                                                                  : range.length);
    return std::unique_ptr<ObjectReader>(new Reader(std::move(part), it->second.second));
  }
  absl::StatusOr<ObjectInfo> Stat(absl::string_view key) override {
    std::lock_guard<std::mutex> lock(shared_->mu);
    auto it = shared_->objects.find(std::string(key));
    if (it == shared_->objects.end()) return absl::NotFoundError(absl::StrCat(key));
    return it->second.second;
  }
  absl::StatusOr<ListResult> List(absl::string_view prefix, int, absl::string_view) override {
    std::lock_guard<std::mutex> lock(shared_->mu);
    ListResult r;
    for (const auto& [k, v] : shared_->objects) {
      if (absl::StartsWith(k, prefix)) r.objects.push_back(v.second);
    }
    return r;
  }
  absl::Status Delete(absl::string_view key, const WriteOptions&) override {
    std::lock_guard<std::mutex> lock(shared_->mu);
    if (shared_->objects.erase(std::string(key)) == 0) {
      return absl::NotFoundError(absl::StrCat(key));
    }
    return absl::OkStatus();
  }
  int64_t commits() const {
    std::lock_guard<std::mutex> lock(shared_->mu);
    return shared_->commits;
  }

 private:
  class Writer : public ObjectWriter {
   public:
    Writer(std::shared_ptr<Shared> s, std::string key) : s_(std::move(s)), key_(std::move(key)) {}
    absl::Status Append(absl::string_view d) override {
      data_.append(d.data(), d.size());
      return absl::OkStatus();
    }
    int64_t size() const override { return static_cast<int64_t>(data_.size()); }
    absl::StatusOr<ObjectInfo> Commit() override {
      std::lock_guard<std::mutex> lock(s_->mu);
      ObjectInfo info;
      info.key = key_;
      info.size = size();
      info.generation = ++s_->generation;
      info.updated = absl::Now();
      ++s_->commits;
      s_->objects[key_] = {std::move(data_), info};
      return info;
    }

   private:
    std::shared_ptr<Shared> s_;
    std::string key_, data_;
  };
  class Reader : public ObjectReader {
   public:
    Reader(std::string data, ObjectInfo info) : data_(std::move(data)), info_(std::move(info)) {}
    absl::Status Read(size_t max_bytes, std::string* out) override {
      *out = data_.substr(pos_, max_bytes);
      pos_ += out->size();
      return absl::OkStatus();
    }
    const ObjectInfo& info() const override { return info_; }

   private:
    std::string data_;
    ObjectInfo info_;
    size_t pos_ = 0;
  };
  std::shared_ptr<Shared> shared_ = std::make_shared<Shared>();
};

}  // namespace avatar::deepfake::testing

#endif  // AVATAR_COMMON_DEEPFAKE_TEST_STORE_H_

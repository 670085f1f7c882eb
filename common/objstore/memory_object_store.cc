// In-memory ObjectStore: a sorted map of immutable, shared object bodies under one mutex.
#include "common/objstore/memory_object_store.h"

#include <algorithm>
#include <map>
#include <string>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

struct MemObject {
  // Immutable once published; readers share it so a later write never changes what an
  // open reader sees.
  std::shared_ptr<const std::string> data;
  ObjectInfo info;
};

struct MemState {
  absl::Mutex mu;
  std::map<std::string, MemObject> objects ABSL_GUARDED_BY(mu);
  int64_t last_generation ABSL_GUARDED_BY(mu) = 0;

  // Returns FAILED_PRECONDITION unless `options` holds for the current state of `key`.
  absl::Status CheckPrecondition(const std::string& key, const WriteOptions& options)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu) {
    auto it = objects.find(key);
    return CheckGenerationMatch(key, it == objects.end() ? 0 : it->second.info.generation,
                                options);
  }
};

class MemWriter : public ObjectWriter {
 public:
  MemWriter(std::shared_ptr<MemState> state, std::string key, WriteOptions options)
      : state_(std::move(state)), key_(std::move(key)), options_(options) {}

  absl::Status Append(absl::string_view data) override {
    if (done_) return absl::FailedPreconditionError("Append on a committed object writer");
    buffer_.append(data.data(), data.size());
    sha_.Update(data);
    return absl::OkStatus();
  }

  int64_t size() const override { return static_cast<int64_t>(buffer_.size()); }

  absl::StatusOr<ObjectInfo> Commit() override {
    if (done_) return absl::FailedPreconditionError("Commit called twice on an object writer");
    done_ = true;
    MemObject object;
    object.info.key = key_;
    object.info.size = static_cast<int64_t>(buffer_.size());
    object.info.sha256 = sha_.HexDigest();
    object.data = std::make_shared<const std::string>(std::move(buffer_));
    absl::MutexLock lock(&state_->mu);
    RETURN_IF_ERROR(state_->CheckPrecondition(key_, options_));
    const absl::Time now = absl::Now();
    // Clock steps backwards must not make generations repeat: max(now, previous + 1).
    const int64_t generation = std::max(absl::ToUnixMicros(now), state_->last_generation + 1);
    state_->last_generation = generation;
    object.info.generation = generation;
    object.info.updated = now;
    ObjectInfo info = object.info;
    state_->objects[key_] = std::move(object);
    return info;
  }

 private:
  std::shared_ptr<MemState> state_;
  std::string key_;
  WriteOptions options_;
  std::string buffer_;
  Sha256 sha_;
  bool done_ = false;
};

class MemReader : public ObjectReader {
 public:
  MemReader(std::shared_ptr<const std::string> data, ObjectInfo info, int64_t begin,
            int64_t end)
      : data_(std::move(data)), info_(std::move(info)), pos_(begin), end_(end) {}

  absl::Status Read(size_t max_bytes, std::string* out) override {
    const int64_t n = std::min<int64_t>(static_cast<int64_t>(max_bytes), end_ - pos_);
    out->assign(*data_, static_cast<size_t>(pos_), static_cast<size_t>(n));
    pos_ += n;
    return absl::OkStatus();
  }

  const ObjectInfo& info() const override { return info_; }

 private:
  std::shared_ptr<const std::string> data_;
  ObjectInfo info_;
  int64_t pos_;
  int64_t end_;
};

class MemoryObjectStore : public ObjectStore {
 public:
  MemoryObjectStore() : state_(std::make_shared<MemState>()) {}

  absl::StatusOr<std::unique_ptr<ObjectWriter>> NewWriter(
      absl::string_view key, const WriteOptions& options) override {
    RETURN_IF_ERROR(ValidateKey(key));
    return std::unique_ptr<ObjectWriter>(new MemWriter(state_, std::string(key), options));
  }

  absl::StatusOr<std::unique_ptr<ObjectReader>> NewReader(absl::string_view key,
                                                          ByteRange range) override {
    RETURN_IF_ERROR(ValidateKey(key));
    RETURN_IF_ERROR(ValidateByteRange(range));
    MemObject object;
    {
      absl::MutexLock lock(&state_->mu);
      auto it = state_->objects.find(std::string(key));
      if (it == state_->objects.end()) return NotFound(key);
      object = it->second;
    }
    ASSIGN_OR_RETURN(const int64_t end, ByteRangeEnd(key, range, object.info.size));
    return std::unique_ptr<ObjectReader>(
        new MemReader(std::move(object.data), std::move(object.info), range.offset, end));
  }

  absl::StatusOr<ObjectInfo> Stat(absl::string_view key) override {
    RETURN_IF_ERROR(ValidateKey(key));
    absl::MutexLock lock(&state_->mu);
    auto it = state_->objects.find(std::string(key));
    if (it == state_->objects.end()) return NotFound(key);
    return it->second.info;
  }

  absl::StatusOr<ListResult> List(absl::string_view prefix, int page_size,
                                  absl::string_view page_token) override {
    RETURN_IF_ERROR(ValidateListArgs(prefix, page_size));
    if (!page_token.empty()) {
      RETURN_IF_ERROR(Annotate(ValidateKey(page_token), "invalid page token"));
    }
    ListResult result;
    absl::MutexLock lock(&state_->mu);
    // Resume strictly after the token; a token before the prefix range changes nothing.
    auto it = !page_token.empty() && page_token >= prefix
                  ? state_->objects.upper_bound(std::string(page_token))
                  : state_->objects.lower_bound(std::string(prefix));
    for (; it != state_->objects.end() && absl::StartsWith(it->first, prefix); ++it) {
      if (static_cast<int>(result.objects.size()) == page_size) {
        result.next_page_token = result.objects.back().key;
        break;
      }
      result.objects.push_back(it->second.info);
    }
    return result;
  }

  absl::Status Delete(absl::string_view key, const WriteOptions& options) override {
    RETURN_IF_ERROR(ValidateKey(key));
    const std::string k(key);
    absl::MutexLock lock(&state_->mu);
    auto it = state_->objects.find(k);
    if (it == state_->objects.end()) return NotFound(key);
    RETURN_IF_ERROR(state_->CheckPrecondition(k, options));
    state_->objects.erase(it);
    return absl::OkStatus();
  }

 private:
  static absl::Status NotFound(absl::string_view key) { return ObjectNotFoundError(key); }

  std::shared_ptr<MemState> state_;
};

}  // namespace

std::unique_ptr<ObjectStore> NewMemoryObjectStore() {
  return std::make_unique<MemoryObjectStore>();
}

}  // namespace avatar

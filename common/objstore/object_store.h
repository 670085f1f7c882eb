// ObjectStore: the one storage abstraction for datasets, models, videos and avatars.
// Keys are '/'-separated relative paths (see ValidateKey). Every backend (memory,
// filesystem, S3-compatible) passes the same conformance suite (object_store_conformance.h).
#ifndef AVATAR_COMMON_OBJSTORE_OBJECT_STORE_H_
#define AVATAR_COMMON_OBJSTORE_OBJECT_STORE_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"

namespace avatar {

struct ObjectInfo {
  std::string key;
  int64_t size = 0;
  std::string sha256;      // lowercase hex of the whole object
  int64_t generation = 0;  // > 0; strictly increases each time the key is written
  absl::Time updated;
};

// Preconditions for writes and deletes, for safe retries (TensorStore/GCS style).
struct WriteOptions {
  // If set, the write/delete happens only if the object's current generation equals this
  // value; 0 means "only if the object does not exist". Otherwise FAILED_PRECONDITION.
  std::optional<int64_t> if_generation_match;
};

// A byte range [offset, offset + length); length < 0 means "to the end".
struct ByteRange {
  int64_t offset = 0;
  int64_t length = -1;
};

// Streaming writer: nothing is visible under the key until Commit() succeeds; destroying
// an uncommitted writer discards the data (no partial object is ever visible).
class ObjectWriter {
 public:
  virtual ~ObjectWriter() = default;
  virtual absl::Status Append(absl::string_view data) = 0;
  // Bytes appended so far.
  virtual int64_t size() const = 0;
  // Atomically publishes the object. The writer is unusable afterwards.
  virtual absl::StatusOr<ObjectInfo> Commit() = 0;
};

// Streaming reader over a byte range of one generation of an object.
class ObjectReader {
 public:
  virtual ~ObjectReader() = default;
  // Reads up to max_bytes into *out (replacing its contents); an empty result means EOF.
  virtual absl::Status Read(size_t max_bytes, std::string* out) = 0;
  virtual const ObjectInfo& info() const = 0;
};

struct ListResult {
  std::vector<ObjectInfo> objects;  // sorted by key
  std::string next_page_token;      // empty when there are no more
};

class ObjectStore {
 public:
  virtual ~ObjectStore() = default;

  virtual absl::StatusOr<std::unique_ptr<ObjectWriter>> NewWriter(
      absl::string_view key, const WriteOptions& options = {}) = 0;
  // NOT_FOUND if missing; OUT_OF_RANGE if range.offset > size.
  virtual absl::StatusOr<std::unique_ptr<ObjectReader>> NewReader(absl::string_view key,
                                                                  ByteRange range = {}) = 0;
  virtual absl::StatusOr<ObjectInfo> Stat(absl::string_view key) = 0;
  // Keys starting with `prefix` (a plain string prefix, not only whole path segments), in
  // key order, at most page_size (> 0) per page; resume with page_token.
  virtual absl::StatusOr<ListResult> List(absl::string_view prefix, int page_size = 1000,
                                          absl::string_view page_token = "") = 0;
  // NOT_FOUND if missing.
  virtual absl::Status Delete(absl::string_view key, const WriteOptions& options = {}) = 0;

  // Conveniences implemented on top of the virtuals.
  absl::StatusOr<ObjectInfo> Put(absl::string_view key, absl::string_view data,
                                 const WriteOptions& options = {});
  absl::StatusOr<std::string> Get(absl::string_view key, ByteRange range = {});
  // Deletes every object under prefix; returns how many were deleted.
  absl::StatusOr<int64_t> DeletePrefix(absl::string_view prefix);
};

// Keys: 1..1024 bytes, '/'-separated segments of [A-Za-z0-9._=+-] characters, no empty,
// "." or ".." segment, no leading '/', no NUL, no segment starting with ".~" (reserved for
// backend metadata). INVALID_ARGUMENT with the reason otherwise.
absl::Status ValidateKey(absl::string_view key);

// Evaluates options.if_generation_match against the object's current generation (0 when it
// does not exist): OK, or FAILED_PRECONDITION naming the key and both generations. Shared
// by backends so every one reports a lost race the same way.
absl::Status CheckGenerationMatch(absl::string_view key, int64_t current_generation,
                                  const WriteOptions& options);

// NOT_FOUND naming the key, as every backend reports a missing object.
absl::Status ObjectNotFoundError(absl::string_view key);

// NewReader's range checks, shared so every backend answers alike: INVALID_ARGUMENT for a
// negative offset; for an object of `size` bytes, OUT_OF_RANGE if the offset is past its
// end, else the range's end clipped to the object.
absl::Status ValidateByteRange(const ByteRange& range);
absl::StatusOr<int64_t> ByteRangeEnd(absl::string_view key, const ByteRange& range,
                                     int64_t size);

// Checks List() arguments the same way in every backend: `prefix` is empty or at most 1024
// bytes of key characters and '/'; page_size > 0. INVALID_ARGUMENT with the reason otherwise.
absl::Status ValidateListArgs(absl::string_view prefix, int page_size);

}  // namespace avatar

#endif  // AVATAR_COMMON_OBJSTORE_OBJECT_STORE_H_

// POSIX file helpers and the metadata-sidecar codec used by the filesystem ObjectStore
// (fs_object_store.cc). Internal to common/objstore; errno is turned into absl::Status here.
#ifndef AVATAR_COMMON_OBJSTORE_FS_IO_H_
#define AVATAR_COMMON_OBJSTORE_FS_IO_H_

#include <sys/types.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"

namespace avatar {
namespace objstore_internal {

// Contents of <root>/meta/<key>; see the layout comment in fs_object_store.h.
struct FileMeta {
  int64_t size = 0;
  std::string sha256;
  int64_t generation = 0;
  int64_t updated_us = 0;
  uint64_t inode = 0;  // inode of the data file this metadata describes
};

std::string EncodeMeta(const FileMeta& meta);
// INVALID_ARGUMENT (DATA_LOSS-like, but callers just repair) if `text` is not a valid sidecar.
absl::StatusOr<FileMeta> DecodeMeta(absl::string_view text);

// ValidateKey plus the filesystem's own limit: each key segment becomes a file or directory
// name, so it may be at most 255 bytes (NAME_MAX).
absl::Status ValidateFsKey(absl::string_view key);
// "a/b/c" -> "a/b"; "c" -> "".
absl::string_view ParentOf(absl::string_view key);

// Status for a failed syscall: code chosen from errno, message "<what> <path>: <strerror>".
absl::Status ErrnoStatus(int err, absl::string_view what, absl::string_view path);

// Closes the descriptor on destruction.
class UniqueFd {
 public:
  UniqueFd() = default;
  explicit UniqueFd(int fd) : fd_(fd) {}
  UniqueFd(UniqueFd&& other) noexcept : fd_(other.release()) {}
  UniqueFd& operator=(UniqueFd&& other) noexcept;
  UniqueFd(const UniqueFd&) = delete;
  UniqueFd& operator=(const UniqueFd&) = delete;
  ~UniqueFd();
  int get() const { return fd_; }
  bool valid() const { return fd_ >= 0; }
  int release();

 private:
  int fd_ = -1;
};

absl::Status WriteAll(int fd, absl::string_view data, absl::string_view path);
// Reads up to `n` bytes at `offset` (fewer only at EOF).
absl::StatusOr<std::string> PreadUpTo(int fd, int64_t offset, size_t n, absl::string_view path);
absl::Status FsyncFd(int fd, absl::string_view path);
absl::Status FsyncDir(const std::string& dir);
// Whole small file; NOT_FOUND if it does not exist.
absl::StatusOr<std::string> ReadSmallFile(const std::string& path);
// Writes `data` to a new file at `path` (O_EXCL), optionally fsynced.
absl::Status WriteNewFile(const std::string& path, absl::string_view data, bool sync);
// mkdir -p below an existing `base`: creates base/rel's directories. A component that exists
// as a non-directory gives FAILED_PRECONDITION naming it. With `sync`, fsyncs each parent
// whose entries changed.
absl::Status MakeDirs(const std::string& base, absl::string_view rel, bool sync);
// Plain mkdir -p of an absolute or relative path (used for the root at open).
absl::Status MakeDirsAbsolute(const std::string& path);
// Streams the file's bytes through SHA-256.
absl::StatusOr<std::string> Sha256OfFd(int fd, absl::string_view path);

// Per-key mutexes, created on demand and freed when the last holder releases them.
class KeyLockTable {
 public:
  class Lock {
   public:
    Lock(KeyLockTable* table, std::string key);
    ~Lock();
    Lock(const Lock&) = delete;
    Lock& operator=(const Lock&) = delete;

   private:
    KeyLockTable* table_;
    std::string key_;
    absl::Mutex* mu_;
  };

 private:
  struct Entry {
    absl::Mutex mu;
    int refs = 0;
  };
  absl::Mutex mu_;
  absl::flat_hash_map<std::string, std::unique_ptr<Entry>> entries_ ABSL_GUARDED_BY(mu_);
};

}  // namespace objstore_internal
}  // namespace avatar

#endif  // AVATAR_COMMON_OBJSTORE_FS_IO_H_

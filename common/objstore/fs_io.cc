// POSIX helpers and the metadata-sidecar codec for the filesystem ObjectStore.
#include "common/objstore/fs_io.h"

#include <errno.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstring>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/objstore/object_store.h"
#include "common/util/sha256.h"

namespace avatar {
namespace objstore_internal {
namespace {

constexpr absl::string_view kMetaMagic = "avatar-object-meta v1";
constexpr size_t kHashChunkBytes = 1 << 20;

}  // namespace

absl::Status ValidateFsKey(absl::string_view key) {
  absl::Status status = ValidateKey(key);
  if (!status.ok()) return status;
  constexpr size_t kMaxSegmentBytes = 255;
  size_t start = 0;
  while (start < key.size()) {
    size_t end = key.find('/', start);
    if (end == absl::string_view::npos) end = key.size();
    if (end - start > kMaxSegmentBytes) {
      return absl::InvalidArgumentError(absl::StrCat(
          "invalid object key \"", key.substr(0, 80), key.size() > 80 ? "..." : "",
          "\": path segment at offset ", start, " is ", end - start,
          " bytes long; the filesystem backend allows at most ", kMaxSegmentBytes));
    }
    start = end + 1;
  }
  return absl::OkStatus();
}

absl::string_view ParentOf(absl::string_view key) {
  const size_t slash = key.rfind('/');
  return slash == absl::string_view::npos ? absl::string_view() : key.substr(0, slash);
}

std::string EncodeMeta(const FileMeta& meta) {
  return absl::StrCat(kMetaMagic, "\nsize ", meta.size, "\nsha256 ", meta.sha256,
                      "\ngeneration ", meta.generation, "\nupdated_us ", meta.updated_us,
                      "\ninode ", meta.inode, "\n");
}

absl::StatusOr<FileMeta> DecodeMeta(absl::string_view text) {
  std::vector<absl::string_view> lines = absl::StrSplit(text, '\n', absl::SkipEmpty());
  if (lines.empty() || lines[0] != kMetaMagic) {
    return absl::InvalidArgumentError("metadata sidecar has no \"avatar-object-meta v1\" line");
  }
  FileMeta meta;
  int seen = 0;
  for (size_t i = 1; i < lines.size(); ++i) {
    const size_t space = lines[i].find(' ');
    if (space == absl::string_view::npos) {
      return absl::InvalidArgumentError(absl::StrCat("bad metadata line \"", lines[i], "\""));
    }
    const absl::string_view name = lines[i].substr(0, space);
    const absl::string_view value = lines[i].substr(space + 1);
    bool ok = true;
    if (name == "size") {
      ok = absl::SimpleAtoi(value, &meta.size) && meta.size >= 0;
    } else if (name == "sha256") {
      meta.sha256 = std::string(value);
      ok = meta.sha256.size() == 64;
    } else if (name == "generation") {
      ok = absl::SimpleAtoi(value, &meta.generation) && meta.generation > 0;
    } else if (name == "updated_us") {
      ok = absl::SimpleAtoi(value, &meta.updated_us);
    } else if (name == "inode") {
      ok = absl::SimpleAtoi(value, &meta.inode);
    } else {
      continue;  // unknown fields from a newer writer are ignored
    }
    if (!ok) {
      return absl::InvalidArgumentError(absl::StrCat("bad metadata value \"", lines[i], "\""));
    }
    ++seen;
  }
  if (seen < 5) return absl::InvalidArgumentError("metadata sidecar is missing fields");
  return meta;
}

absl::Status ErrnoStatus(int err, absl::string_view what, absl::string_view path) {
  const std::string message = absl::StrCat(what, " ", path, ": ", std::strerror(err));
  switch (err) {
    case ENOENT:
      return absl::NotFoundError(message);
    case EEXIST:
      return absl::AlreadyExistsError(message);
    case EACCES:
    case EPERM:
    case EROFS:
      return absl::PermissionDeniedError(message);
    case ENOSPC:
    case EDQUOT:
    case EMFILE:
    case ENFILE:
      return absl::ResourceExhaustedError(message);
    case EINTR:
    case EAGAIN:
    case EIO:
      return absl::UnavailableError(message);
    case ENOTDIR:
    case EISDIR:
    case ENOTEMPTY:
      return absl::FailedPreconditionError(message);
    default:
      return absl::InternalError(message);
  }
}

UniqueFd& UniqueFd::operator=(UniqueFd&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = other.release();
  }
  return *this;
}

UniqueFd::~UniqueFd() {
  if (fd_ >= 0) ::close(fd_);
}

int UniqueFd::release() {
  const int fd = fd_;
  fd_ = -1;
  return fd;
}

absl::Status WriteAll(int fd, absl::string_view data, absl::string_view path) {
  while (!data.empty()) {
    const ssize_t n = ::write(fd, data.data(), data.size());
    if (n < 0) {
      if (errno == EINTR) continue;
      return ErrnoStatus(errno, "write", path);
    }
    data.remove_prefix(static_cast<size_t>(n));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> PreadUpTo(int fd, int64_t offset, size_t n,
                                      absl::string_view path) {
  std::string out(n, '\0');
  size_t done = 0;
  while (done < n) {
    const ssize_t r = ::pread(fd, &out[done], n - done, static_cast<off_t>(offset + done));
    if (r < 0) {
      if (errno == EINTR) continue;
      return ErrnoStatus(errno, "read", path);
    }
    if (r == 0) break;
    done += static_cast<size_t>(r);
  }
  out.resize(done);
  return out;
}

absl::Status FsyncFd(int fd, absl::string_view path) {
  if (::fsync(fd) != 0) return ErrnoStatus(errno, "fsync", path);
  return absl::OkStatus();
}

absl::Status FsyncDir(const std::string& dir) {
  UniqueFd fd(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
  if (!fd.valid()) return ErrnoStatus(errno, "open directory", dir);
  return FsyncFd(fd.get(), dir);
}

absl::StatusOr<std::string> ReadSmallFile(const std::string& path) {
  UniqueFd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (!fd.valid()) return ErrnoStatus(errno, "open", path);
  std::string out;
  while (true) {
    absl::StatusOr<std::string> chunk = PreadUpTo(fd.get(), out.size(), 4096, path);
    if (!chunk.ok()) return chunk.status();
    if (chunk->empty()) break;
    out += *chunk;
  }
  return out;
}

absl::Status WriteNewFile(const std::string& path, absl::string_view data, bool sync) {
  UniqueFd fd(::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644));
  if (!fd.valid()) return ErrnoStatus(errno, "create", path);
  absl::Status status = WriteAll(fd.get(), data, path);
  if (status.ok() && sync) status = FsyncFd(fd.get(), path);
  if (!status.ok()) ::unlink(path.c_str());
  return status;
}

absl::Status MakeDirs(const std::string& base, absl::string_view rel, bool sync) {
  std::string path = base;
  for (absl::string_view part : absl::StrSplit(rel, '/', absl::SkipEmpty())) {
    const std::string parent = path;
    absl::StrAppend(&path, "/", part);
    if (::mkdir(path.c_str(), 0755) == 0) {
      if (sync) {
        absl::Status status = FsyncDir(parent);
        if (!status.ok()) return status;
      }
      continue;
    }
    const int err = errno;
    struct stat st;
    if (err == EEXIST && ::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) continue;
    if (err == EEXIST || err == ENOTDIR) {
      return absl::FailedPreconditionError(
          absl::StrCat(path, " exists and is not a directory"));
    }
    return ErrnoStatus(err, "mkdir", path);
  }
  return absl::OkStatus();
}

absl::Status MakeDirsAbsolute(const std::string& path) {
  if (path.empty()) return absl::InvalidArgumentError("empty directory path");
  const bool absolute = path[0] == '/';
  return MakeDirs(absolute ? "" : ".", path, /*sync=*/false);
}

absl::StatusOr<std::string> Sha256OfFd(int fd, absl::string_view path) {
  Sha256 sha;
  int64_t offset = 0;
  while (true) {
    absl::StatusOr<std::string> chunk = PreadUpTo(fd, offset, kHashChunkBytes, path);
    if (!chunk.ok()) return chunk.status();
    if (chunk->empty()) break;
    sha.Update(*chunk);
    offset += static_cast<int64_t>(chunk->size());
  }
  return sha.HexDigest();
}

KeyLockTable::Lock::Lock(KeyLockTable* table, std::string key)
    : table_(table), key_(std::move(key)) {
  {
    absl::MutexLock lock(&table_->mu_);
    std::unique_ptr<Entry>& entry = table_->entries_[key_];
    if (entry == nullptr) entry = std::make_unique<Entry>();
    ++entry->refs;
    mu_ = &entry->mu;
  }
  mu_->Lock();
}

KeyLockTable::Lock::~Lock() {
  mu_->Unlock();
  absl::MutexLock lock(&table_->mu_);
  auto it = table_->entries_.find(key_);
  if (--it->second->refs == 0) table_->entries_.erase(it);
}

}  // namespace objstore_internal
}  // namespace avatar

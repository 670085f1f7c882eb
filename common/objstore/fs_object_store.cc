// Filesystem ObjectStore; the on-disk layout and the commit/repair protocol are described at
// the top of fs_object_store.h.
#include "common/objstore/fs_object_store.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <optional>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "common/objstore/fs_io.h"
#include "common/util/ids.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

using objstore_internal::DecodeMeta;
using objstore_internal::EncodeMeta;
using objstore_internal::ErrnoStatus;
using objstore_internal::FileMeta;
using objstore_internal::KeyLockTable;
using objstore_internal::ParentOf;
using objstore_internal::ValidateFsKey;
using objstore_internal::UniqueFd;

// A rename can meet a parent directory that a concurrent writer just removed as stale;
// re-creating it and retrying a few times always converges in practice.
constexpr int kMaxPlaceAttempts = 4;

absl::Status NotFound(absl::string_view key) { return ObjectNotFoundError(key); }

ObjectInfo InfoFromMeta(absl::string_view key, const FileMeta& meta) {
  ObjectInfo info;
  info.key = std::string(key);
  info.size = meta.size;
  info.sha256 = meta.sha256;
  info.generation = meta.generation;
  info.updated = absl::FromUnixMicros(meta.updated_us);
  return info;
}

// One generation of an object: an open data file and the metadata that describes it.
struct Opened {
  UniqueFd fd;
  ObjectInfo info;
};

class FsState {
 public:
  FsState(FsObjectStoreOptions options, UniqueFd lock_fd)
      : options_(std::move(options)),
        objects_dir_(options_.root + "/objects"),
        meta_dir_(options_.root + "/meta"),
        tmp_dir_(options_.root + "/tmp"),
        lock_fd_(std::move(lock_fd)) {}

  const FsObjectStoreOptions& options() const { return options_; }
  std::string DataPath(absl::string_view key) const { return absl::StrCat(objects_dir_, "/", key); }
  std::string MetaPath(absl::string_view key) const { return absl::StrCat(meta_dir_, "/", key); }
  std::string NewTempPath(absl::string_view suffix) const {
    return absl::StrCat(tmp_dir_, "/", NewId("w"), suffix);
  }

  // The current generation of `key`, repairing a crash-inconsistent sidecar first. Takes the
  // key lock only when the lock-free check fails. NOT_FOUND if the object does not exist.
  absl::StatusOr<Opened> Open(absl::string_view key) {
    std::optional<Opened> opened;
    bool consistent = false;
    RETURN_IF_ERROR(TryOpen(key, &opened, &consistent, nullptr));
    if (!opened.has_value()) return NotFound(key);
    if (consistent) return std::move(*opened);
    // Possibly a commit in flight: under the key lock no commit is, so a mismatch then is
    // real crash damage.
    KeyLockTable::Lock lock(&key_locks_, std::string(key));
    ASSIGN_OR_RETURN(std::optional<Opened> locked, OpenLocked(key));
    if (!locked.has_value()) return NotFound(key);
    return std::move(*locked);
  }

  // Like Open, for callers holding the key lock; nullopt if the object does not exist.
  absl::StatusOr<std::optional<Opened>> OpenLocked(absl::string_view key) {
    std::optional<Opened> opened;
    bool consistent = false;
    std::optional<FileMeta> old_meta;
    RETURN_IF_ERROR(TryOpen(key, &opened, &consistent, &old_meta));
    if (opened.has_value() && !consistent) RETURN_IF_ERROR(Repair(key, old_meta, &*opened));
    return opened;
  }

  absl::StatusOr<ObjectInfo> Commit(absl::string_view key, const WriteOptions& options,
                                    const std::string& data_tmp, const FileMeta& partial) {
    KeyLockTable::Lock lock(&key_locks_, std::string(key));
    ASSIGN_OR_RETURN(std::optional<Opened> current, OpenLocked(key));
    const int64_t current_generation = current.has_value() ? current->info.generation : 0;
    current.reset();
    RETURN_IF_ERROR(CheckGenerationMatch(key, current_generation, options));
    FileMeta meta = partial;
    meta.generation = NextGeneration(current_generation);
    meta.updated_us = absl::ToUnixMicros(absl::Now());
    const std::string meta_tmp = NewTempPath(".meta");
    RETURN_IF_ERROR(objstore_internal::WriteNewFile(meta_tmp, EncodeMeta(meta), options_.fsync));
    absl::ReaderMutexLock tree(&tree_mu_);
    absl::Status status = Place(data_tmp, objects_dir_, key);
    if (!status.ok()) {
      ::unlink(meta_tmp.c_str());
      return status;
    }
    status = Place(meta_tmp, meta_dir_, key);
    if (!status.ok()) {
      ::unlink(meta_tmp.c_str());
      return Annotate(status, absl::StrCat("object \"", key,
                                           "\" was written but its metadata was not (it is "
                                           "repaired on the next read)"));
    }
    if (options_.fsync) {
      RETURN_IF_ERROR(SyncParents(key));
    }
    return InfoFromMeta(key, meta);
  }

  absl::Status Delete(absl::string_view key, const WriteOptions& options) {
    KeyLockTable::Lock lock(&key_locks_, std::string(key));
    ASSIGN_OR_RETURN(std::optional<Opened> current, OpenLocked(key));
    if (!current.has_value()) return NotFound(key);
    const int64_t generation = current->info.generation;
    current.reset();
    RETURN_IF_ERROR(CheckGenerationMatch(key, generation, options));
    // Meta first: a crash in between leaves data without meta, which is repaired, never
    // meta without data.
    const std::string meta_path = MetaPath(key);
    if (::unlink(meta_path.c_str()) != 0 && errno != ENOENT) {
      return ErrnoStatus(errno, "unlink", meta_path);
    }
    const std::string data_path = DataPath(key);
    if (::unlink(data_path.c_str()) != 0 && errno != ENOENT) {
      return ErrnoStatus(errno, "unlink", data_path);
    }
    if (options_.fsync) RETURN_IF_ERROR(SyncParents(key));
    absl::WriterMutexLock tree(&tree_mu_);
    PruneEmptyDirs(objects_dir_, key);
    PruneEmptyDirs(meta_dir_, key);
    return absl::OkStatus();
  }

  // Walks objects/ in key order calling visit(key) for each candidate key >= the prefix
  // range start and > page_token; visit returns false to stop.
  absl::Status Walk(const std::string& rel_dir, absl::string_view prefix,
                    absl::string_view token, const std::function<bool(const std::string&)>& visit,
                    bool* stop);

 private:
  absl::Status TryOpen(absl::string_view key, std::optional<Opened>* out, bool* consistent,
                       std::optional<FileMeta>* old_meta);
  absl::Status Repair(absl::string_view key, const std::optional<FileMeta>& old_meta,
                      Opened* opened);
  absl::Status Place(const std::string& tmp, const std::string& base, absl::string_view key);
  absl::Status SyncParents(absl::string_view key) {
    const absl::string_view parent = ParentOf(key);
    const std::string suffix = parent.empty() ? "" : absl::StrCat("/", parent);
    RETURN_IF_ERROR(objstore_internal::FsyncDir(objects_dir_ + suffix));
    return objstore_internal::FsyncDir(meta_dir_ + suffix);
  }
  void PruneEmptyDirs(const std::string& base, absl::string_view key)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(tree_mu_) {
    for (absl::string_view dir = ParentOf(key); !dir.empty(); dir = ParentOf(dir)) {
      if (::rmdir(absl::StrCat(base, "/", dir).c_str()) != 0) break;  // not empty: done
    }
  }
  int64_t NextGeneration(int64_t previous) {
    absl::MutexLock lock(&generation_mu_);
    last_generation_ = std::max({absl::ToUnixMicros(absl::Now()), previous + 1,
                                 last_generation_ + 1});
    return last_generation_;
  }

  const FsObjectStoreOptions options_;
  const std::string objects_dir_;
  const std::string meta_dir_;
  const std::string tmp_dir_;
  UniqueFd lock_fd_;  // holds the root's flock for the store's lifetime
  KeyLockTable key_locks_;
  // Shared while creating parent directories and renaming into them; exclusive while
  // pruning empty directories, so a prune never removes a directory a commit is filling.
  absl::Mutex tree_mu_;
  absl::Mutex generation_mu_;
  int64_t last_generation_ ABSL_GUARDED_BY(generation_mu_) = 0;
};

absl::Status FsState::TryOpen(absl::string_view key, std::optional<Opened>* out,
                              bool* consistent, std::optional<FileMeta>* old_meta) {
  *consistent = false;
  out->reset();
  const std::string data_path = DataPath(key);
  // O_NOFOLLOW: the store never creates symlinks; one planted under objects/ is not an object.
  UniqueFd fd(::open(data_path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW));
  if (!fd.valid()) {
    if (errno == ENOENT || errno == ENOTDIR || errno == ELOOP) return absl::OkStatus();
    return ErrnoStatus(errno, "open", data_path);
  }
  struct stat st;
  if (::fstat(fd.get(), &st) != 0) return ErrnoStatus(errno, "fstat", data_path);
  if (!S_ISREG(st.st_mode)) return absl::OkStatus();  // a directory of other keys
  Opened opened;
  opened.fd = std::move(fd);
  opened.info.key = std::string(key);
  opened.info.size = st.st_size;
  const std::string meta_path = MetaPath(key);
  absl::StatusOr<std::string> text = objstore_internal::ReadSmallFile(meta_path);
  if (!text.ok() && !absl::IsNotFound(text.status()) &&
      !absl::IsFailedPrecondition(text.status())) {
    return text.status();
  }
  if (text.ok()) {
    absl::StatusOr<FileMeta> meta = DecodeMeta(*text);
    if (meta.ok()) {
      if (meta->inode == static_cast<uint64_t>(st.st_ino) && meta->size == st.st_size) {
        opened.info = InfoFromMeta(key, *meta);
        *consistent = true;
      }
      if (old_meta != nullptr) *old_meta = *meta;
    }
  }
  *out = std::move(opened);
  return absl::OkStatus();
}

absl::Status FsState::Repair(absl::string_view key, const std::optional<FileMeta>& old_meta,
                             Opened* opened) {
  const std::string data_path = DataPath(key);
  struct stat st;
  if (::fstat(opened->fd.get(), &st) != 0) return ErrnoStatus(errno, "fstat", data_path);
  FileMeta meta;
  meta.size = st.st_size;
  ASSIGN_OR_RETURN(meta.sha256, objstore_internal::Sha256OfFd(opened->fd.get(), data_path));
  meta.generation = NextGeneration(old_meta.has_value() ? old_meta->generation : 0);
  meta.updated_us = absl::ToUnixMicros(absl::Now());
  meta.inode = static_cast<uint64_t>(st.st_ino);
  const std::string meta_tmp = NewTempPath(".meta");
  RETURN_IF_ERROR(objstore_internal::WriteNewFile(meta_tmp, EncodeMeta(meta), options_.fsync));
  absl::ReaderMutexLock tree(&tree_mu_);
  absl::Status status = Place(meta_tmp, meta_dir_, key);
  if (!status.ok()) {
    ::unlink(meta_tmp.c_str());
    return Annotate(status, absl::StrCat("repairing metadata of object \"", key, "\""));
  }
  if (options_.fsync) RETURN_IF_ERROR(SyncParents(key));
  opened->info = InfoFromMeta(key, meta);
  return absl::OkStatus();
}

absl::Status FsState::Place(const std::string& tmp, const std::string& base,
                            absl::string_view key) {
  const std::string target = absl::StrCat(base, "/", key);
  for (int attempt = 0; attempt < kMaxPlaceAttempts; ++attempt) {
    absl::Status status = objstore_internal::MakeDirs(base, ParentOf(key), options_.fsync);
    if (absl::IsFailedPrecondition(status)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "cannot store object \"", key, "\": a shorter key on its path is an object (",
          status.message(), "); the filesystem backend cannot keep keys under another key"));
    }
    RETURN_IF_ERROR(status);
    if (::rename(tmp.c_str(), target.c_str()) == 0) return absl::OkStatus();
    const int err = errno;
    if (err == ENOENT) continue;  // parent removed between mkdir and rename
    if (err == EISDIR || err == ENOTEMPTY || err == EEXIST) {
      if (::rmdir(target.c_str()) == 0) continue;  // a stale empty directory from a crash
      return absl::FailedPreconditionError(absl::StrCat(
          "cannot store object \"", key, "\": other objects exist under \"", key,
          "/\" and the filesystem backend cannot keep a key that is also a directory"));
    }
    if (err == ENOTDIR) {
      return absl::FailedPreconditionError(absl::StrCat(
          "cannot store object \"", key, "\": a shorter key on its path is an object"));
    }
    return ErrnoStatus(err, "rename into", target);
  }
  return absl::UnavailableError(absl::StrCat("cannot store object \"", key,
                                             "\": its directory kept disappearing; retry"));
}

absl::Status FsState::Walk(const std::string& rel_dir, absl::string_view prefix,
                           absl::string_view token,
                           const std::function<bool(const std::string&)>& visit, bool* stop) {
  const std::string dir_path = rel_dir.empty() ? objects_dir_ : absl::StrCat(objects_dir_, "/", rel_dir);
  DIR* dir = ::opendir(dir_path.c_str());
  if (dir == nullptr) {
    if (errno == ENOENT || errno == ENOTDIR) return absl::OkStatus();  // pruned meanwhile
    return ErrnoStatus(errno, "opendir", dir_path);
  }
  struct Entry {
    std::string order;  // full key, with a trailing '/' for directories: sorts like keys do
    bool is_dir;
  };
  std::vector<Entry> entries;
  while (struct dirent* e = ::readdir(dir)) {
    const absl::string_view name = e->d_name;
    if (name == "." || name == "..") continue;
    const std::string full = rel_dir.empty() ? std::string(name) : absl::StrCat(rel_dir, "/", name);
    bool is_dir = e->d_type == DT_DIR;
    bool is_reg = e->d_type == DT_REG;
    if (e->d_type == DT_UNKNOWN) {
      struct stat st;
      if (::lstat(absl::StrCat(objects_dir_, "/", full).c_str(), &st) != 0) continue;
      is_dir = S_ISDIR(st.st_mode);
      is_reg = S_ISREG(st.st_mode);
    }
    if ((!is_dir && !is_reg) || !ValidateKey(full).ok()) continue;  // not ours
    entries.push_back({is_dir ? full + "/" : full, is_dir});
  }
  ::closedir(dir);
  std::sort(entries.begin(), entries.end(),
            [](const Entry& a, const Entry& b) { return a.order < b.order; });
  for (const Entry& entry : entries) {
    const absl::string_view order = entry.order;
    const bool in_prefix = absl::StartsWith(order, prefix);
    const bool leads_to_prefix = entry.is_dir && absl::StartsWith(prefix, order);
    if (!in_prefix && !leads_to_prefix) {
      if (order > prefix) break;  // sorted: everything after is past the prefix range
      continue;
    }
    if (entry.is_dir) {
      // Skip a subtree whose keys all sort at or before the token.
      if (!token.empty() && token > order && !absl::StartsWith(token, order)) continue;
      RETURN_IF_ERROR(Walk(entry.order.substr(0, entry.order.size() - 1), prefix, token,
                           visit, stop));
      if (*stop) return absl::OkStatus();
    } else if (token.empty() || order > token) {
      if (!visit(entry.order)) {
        *stop = true;
        return absl::OkStatus();
      }
    }
  }
  return absl::OkStatus();
}

class FsWriter : public ObjectWriter {
 public:
  FsWriter(std::shared_ptr<FsState> state, std::string key, WriteOptions options,
           std::string tmp_path, UniqueFd fd)
      : state_(std::move(state)),
        key_(std::move(key)),
        options_(options),
        tmp_path_(std::move(tmp_path)),
        fd_(std::move(fd)) {}

  ~FsWriter() override {
    if (!tmp_path_.empty()) ::unlink(tmp_path_.c_str());
  }

  absl::Status Append(absl::string_view data) override {
    if (!fd_.valid()) return absl::FailedPreconditionError("Append on a finished object writer");
    RETURN_IF_ERROR(objstore_internal::WriteAll(fd_.get(), data, tmp_path_));
    sha_.Update(data);
    size_ += static_cast<int64_t>(data.size());
    return absl::OkStatus();
  }

  int64_t size() const override { return size_; }

  absl::StatusOr<ObjectInfo> Commit() override {
    if (!fd_.valid()) return absl::FailedPreconditionError("Commit on a finished object writer");
    UniqueFd fd = std::move(fd_);
    if (state_->options().fsync) RETURN_IF_ERROR(objstore_internal::FsyncFd(fd.get(), tmp_path_));
    struct stat st;
    if (::fstat(fd.get(), &st) != 0) return ErrnoStatus(errno, "fstat", tmp_path_);
    FileMeta meta;
    meta.size = size_;
    meta.sha256 = sha_.HexDigest();
    meta.inode = static_cast<uint64_t>(st.st_ino);
    ASSIGN_OR_RETURN(ObjectInfo info, state_->Commit(key_, options_, tmp_path_, meta));
    tmp_path_.clear();  // renamed into place: nothing to clean up
    return info;
  }

 private:
  std::shared_ptr<FsState> state_;
  std::string key_;
  WriteOptions options_;
  std::string tmp_path_;
  UniqueFd fd_;
  Sha256 sha_;
  int64_t size_ = 0;
};

class FsReader : public ObjectReader {
 public:
  FsReader(Opened opened, int64_t begin, int64_t end, std::string path)
      : opened_(std::move(opened)), pos_(begin), end_(end), path_(std::move(path)) {}

  absl::Status Read(size_t max_bytes, std::string* out) override {
    const int64_t n = std::min<int64_t>(static_cast<int64_t>(max_bytes), end_ - pos_);
    if (n <= 0) {
      out->clear();
      return absl::OkStatus();
    }
    ASSIGN_OR_RETURN(*out, objstore_internal::PreadUpTo(opened_.fd.get(), pos_,
                                                        static_cast<size_t>(n), path_));
    if (static_cast<int64_t>(out->size()) != n) {
      return absl::DataLossError(absl::StrCat(path_, " is shorter than its metadata says"));
    }
    pos_ += n;
    return absl::OkStatus();
  }

  const ObjectInfo& info() const override { return opened_.info; }

 private:
  Opened opened_;
  int64_t pos_;
  int64_t end_;
  std::string path_;
};

class FsObjectStore : public ObjectStore {
 public:
  explicit FsObjectStore(std::shared_ptr<FsState> state) : state_(std::move(state)) {}

  absl::StatusOr<std::unique_ptr<ObjectWriter>> NewWriter(
      absl::string_view key, const WriteOptions& options) override {
    RETURN_IF_ERROR(ValidateFsKey(key));
    std::string tmp = state_->NewTempPath(".data");
    UniqueFd fd(::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644));
    if (!fd.valid()) return ErrnoStatus(errno, "create", tmp);
    return std::unique_ptr<ObjectWriter>(
        new FsWriter(state_, std::string(key), options, std::move(tmp), std::move(fd)));
  }

  absl::StatusOr<std::unique_ptr<ObjectReader>> NewReader(absl::string_view key,
                                                          ByteRange range) override {
    RETURN_IF_ERROR(ValidateFsKey(key));
    RETURN_IF_ERROR(ValidateByteRange(range));
    ASSIGN_OR_RETURN(Opened opened, state_->Open(key));
    ASSIGN_OR_RETURN(const int64_t end, ByteRangeEnd(key, range, opened.info.size));
    return std::unique_ptr<ObjectReader>(
        new FsReader(std::move(opened), range.offset, end, state_->DataPath(key)));
  }

  absl::StatusOr<ObjectInfo> Stat(absl::string_view key) override {
    RETURN_IF_ERROR(ValidateFsKey(key));
    ASSIGN_OR_RETURN(Opened opened, state_->Open(key));
    return std::move(opened.info);
  }

  absl::StatusOr<ListResult> List(absl::string_view prefix, int page_size,
                                  absl::string_view page_token) override {
    RETURN_IF_ERROR(ValidateListArgs(prefix, page_size));
    if (!page_token.empty()) {
      RETURN_IF_ERROR(Annotate(ValidateKey(page_token), "invalid page token"));
    }
    ListResult result;
    absl::Status visit_status;
    bool more = false;
    auto visit = [&](const std::string& key) {
      if (static_cast<int>(result.objects.size()) == page_size) {
        // Only a candidate: confirm it still exists before promising another page.
        absl::StatusOr<ObjectInfo> info = Stat(key);
        if (info.ok()) {
          more = true;
          return false;
        }
        if (!absl::IsNotFound(info.status())) visit_status = info.status();
        return visit_status.ok();
      }
      absl::StatusOr<Opened> opened = state_->Open(key);
      if (opened.ok()) {
        result.objects.push_back(std::move(opened->info));
      } else if (!absl::IsNotFound(opened.status())) {  // deleted meanwhile: skip
        visit_status = opened.status();
        return false;
      }
      return true;
    };
    bool stop = false;
    RETURN_IF_ERROR(state_->Walk("", prefix, page_token, visit, &stop));
    RETURN_IF_ERROR(visit_status);
    if (more) result.next_page_token = result.objects.back().key;
    return result;
  }

  absl::Status Delete(absl::string_view key, const WriteOptions& options) override {
    RETURN_IF_ERROR(ValidateFsKey(key));
    return state_->Delete(key, options);
  }

 private:
  std::shared_ptr<FsState> state_;
};

absl::Status RemoveStaleTempFiles(const std::string& tmp_dir) {
  DIR* dir = ::opendir(tmp_dir.c_str());
  if (dir == nullptr) return ErrnoStatus(errno, "opendir", tmp_dir);
  absl::Status status;
  while (struct dirent* e = ::readdir(dir)) {
    const absl::string_view name = e->d_name;
    if (name == "." || name == "..") continue;
    const std::string path = absl::StrCat(tmp_dir, "/", name);
    if (::unlink(path.c_str()) != 0 && errno != ENOENT) {
      status = ErrnoStatus(errno, "remove stale temp file", path);
      break;
    }
  }
  ::closedir(dir);
  return status;
}

}  // namespace

absl::Status FsObjectStoreOptions::Validate() const {
  if (root.empty()) {
    return absl::InvalidArgumentError("FsObjectStoreOptions.root is empty; set a directory");
  }
  if (root.find('\0') != std::string::npos) {
    return absl::InvalidArgumentError("FsObjectStoreOptions.root contains a NUL byte");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ObjectStore>> NewFsObjectStore(
    const FsObjectStoreOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  FsObjectStoreOptions normalized = options;
  // Absolute, so a later chdir() of the process cannot redirect the store.
  std::error_code error;
  const std::filesystem::path absolute = std::filesystem::absolute(options.root, error);
  if (error) {
    return absl::InvalidArgumentError(absl::StrCat("object store root \"", options.root,
                                                   "\": ", error.message()));
  }
  normalized.root = absolute.lexically_normal().string();
  while (normalized.root.size() > 1 && normalized.root.back() == '/') normalized.root.pop_back();
  const std::string& root = normalized.root;
  RETURN_IF_ERROR(Annotate(objstore_internal::MakeDirsAbsolute(root), "object store root"));
  for (const char* sub : {"objects", "meta", "tmp"}) {
    RETURN_IF_ERROR(objstore_internal::MakeDirs(root, sub, /*sync=*/false));
  }
  const std::string lock_path = root + "/LOCK";
  UniqueFd lock_fd(::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644));
  if (!lock_fd.valid()) return ErrnoStatus(errno, "open", lock_path);
  if (::flock(lock_fd.get(), LOCK_EX | LOCK_NB) != 0) {
    if (errno == EWOULDBLOCK) {
      return absl::FailedPreconditionError(absl::StrCat(
          "object store root ", root, " is already open (", lock_path,
          " is locked by another store instance or process); close that one first"));
    }
    return ErrnoStatus(errno, "flock", lock_path);
  }
  // Safe only because we hold LOCK: no other instance can be streaming into tmp/.
  RETURN_IF_ERROR(RemoveStaleTempFiles(root + "/tmp"));
  auto state = std::make_shared<FsState>(std::move(normalized), std::move(lock_fd));
  return std::unique_ptr<ObjectStore>(new FsObjectStore(std::move(state)));
}

}  // namespace avatar

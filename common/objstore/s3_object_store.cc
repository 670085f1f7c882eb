#include "common/objstore/s3_object_store.h"

#include <algorithm>
#include <atomic>
#include <optional>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/postgres/pg_pool.h"
#include "common/util/ids.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

using pg::I;
using pg::Result;
using pg::T;

constexpr int kCatalogVersion = 1;
constexpr int64_t kReadWindowBytes = int64_t{1} << 20;  // bytes fetched per ranged GET
constexpr int kGarbagePerPass = 32;

std::string CatalogV1(const std::string& s) {
  return absl::StrCat(
      "CREATE TABLE ", s, ".objects (key TEXT COLLATE \"C\" PRIMARY KEY,"
      " generation BIGINT NOT NULL, size BIGINT NOT NULL, sha256 TEXT NOT NULL,"
      " updated_us BIGINT NOT NULL, blob TEXT NOT NULL);"
      "CREATE TABLE ", s, ".object_garbage (blob TEXT COLLATE \"C\" PRIMARY KEY,"
      " delete_after_us BIGINT NOT NULL);"
      "CREATE INDEX object_garbage_due ON ", s, ".object_garbage (delete_after_us);");
}

std::vector<pg::Statement> CatalogStatements() {
  using pg::kInt8;
  using pg::kText;
  return {
      {"lock", "SELECT pg_advisory_xact_lock(hashtextextended($1, 0))", {kText}},
      {"stat", "SELECT generation, size, sha256, updated_us, blob FROM objects WHERE key = $1",
       {kText}},
      {"insert",
       "INSERT INTO objects (key, generation, size, sha256, updated_us, blob)"
       " VALUES ($1, $2, $3, $4, $5, $6)",
       {kText, kInt8, kInt8, kText, kInt8, kText}},
      {"update",
       "UPDATE objects SET generation = $2, size = $3, sha256 = $4, updated_us = $5, blob = $6"
       " WHERE key = $1",
       {kText, kInt8, kInt8, kText, kInt8, kText}},
      {"delete", "DELETE FROM objects WHERE key = $1", {kText}},
      {"retire",
       "INSERT INTO object_garbage (blob, delete_after_us) VALUES ($1, $2) ON CONFLICT DO NOTHING",
       {kText, kInt8}},
      {"due",
       "SELECT blob FROM object_garbage WHERE delete_after_us <= $1 ORDER BY delete_after_us"
       " LIMIT $2",
       {kInt8, kInt8}},
      {"forget", "DELETE FROM object_garbage WHERE blob = $1", {kText}},
      {"list",
       "SELECT key, generation, size, sha256, updated_us FROM objects"
       " WHERE key > $1 AND key >= $2 AND key < $3 ORDER BY key LIMIT $4",
       {kText, kText, kText, kInt8}},
  };
}

// generation, size, sha256, updated_us: the catalog columns from `first` on, in that order
// (the "stat" and "list" statements).
ObjectInfo ReadInfo(const PGresult* r, int row, std::string key, int first) {
  ObjectInfo info;
  info.key = std::move(key);
  info.generation = pg::Int64(r, row, first);
  info.size = pg::Int64(r, row, first + 1);
  info.sha256 = pg::Bytes(r, row, first + 2);
  info.updated = absl::FromUnixMicros(pg::Int64(r, row, first + 3));
  return info;
}

// One catalog row.
struct Entry {
  ObjectInfo info;
  std::string blob;
};

absl::Status NotFound(absl::string_view key) { return ObjectNotFoundError(key); }

int64_t NowMicros() { return absl::ToUnixMicros(absl::Now()); }

// Keys use characters below '~', so "~" bounds the whole key space and a prefix's keys lie
// below the prefix with its last character raised by one.
std::string PrefixEnd(absl::string_view prefix) {
  if (prefix.empty()) return "~";
  std::string end(prefix);
  end.back() = static_cast<char>(end.back() + 1);
  return end;
}

class S3ObjectStore;

class S3Writer : public ObjectWriter {
 public:
  S3Writer(S3ObjectStore* store, std::string key, WriteOptions options);
  ~S3Writer() override;

  absl::Status Append(absl::string_view data) override;
  int64_t size() const override { return size_; }
  absl::StatusOr<ObjectInfo> Commit() override;

 private:
  // Sends buffer_ as the next part, starting the multipart upload with the first.
  absl::Status SendPart();

  S3ObjectStore* store_;
  const std::string key_;
  const WriteOptions options_;
  const std::string blob_;
  Sha256 hash_;
  int64_t size_ = 0;
  std::string buffer_;  // at most part_bytes: the whole object, or the part not yet sent
  std::string upload_id_;            // once the object outgrew one part
  std::vector<std::string> etags_;   // of the parts sent
  absl::Status failed_;              // a part that failed fails the writer
  bool assembled_ = false;
  bool done_ = false;
};

class S3Reader : public ObjectReader {
 public:
  S3Reader(s3::S3Client* s3, Entry entry, int64_t begin, int64_t end)
      : s3_(s3), entry_(std::move(entry)), pos_(begin), end_(end) {}

  absl::Status Read(size_t max_bytes, std::string* out) override {
    out->clear();
    if (pos_ >= end_ || max_bytes == 0) return absl::OkStatus();
    if (window_used_ >= window_.size()) {
      const int64_t n = std::min(end_ - pos_, std::max<int64_t>(kReadWindowBytes, max_bytes));
      absl::StatusOr<std::string> bytes = s3_->Get(entry_.blob, pos_, n);
      if (absl::IsNotFound(bytes.status())) {
        return absl::AbortedError(absl::StrCat(
            "object \"", entry_.info.key, "\" generation ", entry_.info.generation,
            " was replaced and its bytes retired; open a new reader"));
      }
      if (!bytes.ok()) return bytes.status();
      window_ = std::move(bytes).value();
      window_used_ = 0;
      if (window_.empty()) return absl::DataLossError("S3 returned no bytes inside the object");
    }
    const size_t k = std::min(max_bytes, window_.size() - window_used_);
    out->assign(window_, window_used_, k);
    window_used_ += k;
    pos_ += static_cast<int64_t>(k);
    return absl::OkStatus();
  }
  const ObjectInfo& info() const override { return entry_.info; }

 private:
  s3::S3Client* s3_;
  const Entry entry_;
  int64_t pos_;
  const int64_t end_;
  std::string window_;
  size_t window_used_ = 0;
};

class S3ObjectStore : public ObjectStore {
 public:
  S3ObjectStore(S3ObjectStoreOptions options, std::unique_ptr<s3::S3Client> s3,
                std::unique_ptr<pg::Pool> catalog)
      : options_(std::move(options)), s3_(std::move(s3)), catalog_(std::move(catalog)) {
    if (options_.orphan_sweep_interval_s > 0) sweeper_ = std::thread([this] { SweepEvery(); });
  }
  ~S3ObjectStore() override {
    stop_sweeping_.Cancel();
    stop_.Notify();
    if (sweeper_.joinable()) sweeper_.join();
  }

  absl::StatusOr<OrphanSweepStats> SweepOrphans(const OrphanSweepOptions& o) {
    RETURN_IF_ERROR(o.Validate());
    const auto cancelled = [&] { return o.cancel != nullptr && o.cancel->cancelled(); };
    const std::string prefix = absl::StrCat(options_.blob_prefix, "blobs/");
    const absl::Time old_before = absl::Now() - absl::Seconds(o.min_age_s);
    OrphanSweepStats stats;
    std::vector<s3::ListedObject> orphans;
    // Pass 1: S3's listing merged with the catalog's blob names, both in byte order, the
    // catalog's from one cursor in a read-only transaction (one snapshot, constant memory).
    // A blob published after the snapshot is unreferenced here but young, so it is kept.
    RETURN_IF_ERROR(catalog_->With([&](PGconn* c) -> absl::Status {
      RETURN_IF_ERROR(pg::ExecSimple(c, "BEGIN READ ONLY", "object catalog: sweep"));
      absl::Status s = [&]() -> absl::Status {
        RETURN_IF_ERROR(pg::ExecSimple(
            c,
            "DECLARE sweep_blobs NO SCROLL CURSOR FOR SELECT blob COLLATE \"C\" FROM objects"
            " UNION SELECT blob FROM object_garbage ORDER BY 1",
            "object catalog: sweep"));
        std::vector<std::string> refs;
        size_t next_ref = 0;
        bool refs_done = false;
        // The smallest catalog name not below `key`, or null when there is none.
        const auto ref_at_or_after = [&](const std::string& key) -> absl::StatusOr<const std::string*> {
          while (true) {
            for (; next_ref < refs.size(); ++next_ref) {
              if (refs[next_ref] >= key) return &refs[next_ref];
            }
            if (refs_done) return nullptr;
            Result r(PQexec(c, "FETCH FORWARD 1000 FROM sweep_blobs"));
            if (!pg::Ok(r)) return pg::PgStatus(c, r, "object catalog: sweep");
            refs.clear();
            next_ref = 0;
            for (int row = 0; row < PQntuples(r.get()); ++row) {
              refs.push_back(pg::Bytes(r.get(), row, 0));
            }
            refs_done = refs.empty();
          }
        };
        std::string token;
        do {
          if (cancelled()) return absl::CancelledError("orphan sweep cancelled");
          ASSIGN_OR_RETURN(s3::ListPage page, s3_->List(prefix, token, o.page_size));
          for (s3::ListedObject& blob : page.objects) {
            ++stats.blobs;
            ASSIGN_OR_RETURN(const std::string* ref, ref_at_or_after(blob.key));
            if (ref != nullptr && *ref == blob.key) {
              ++stats.referenced;
            } else if (blob.last_modified > old_before) {
              ++stats.young;
            } else {
              orphans.push_back(std::move(blob));
            }
          }
          token = std::move(page.next_token);
          // Bounded memory: the rest waits for the next pass.
        } while (!token.empty() && static_cast<int64_t>(orphans.size()) < o.max_deletes);
        return absl::OkStatus();
      }();
      // Read-only: ending it either way changes nothing.
      const absl::Status end = pg::ExecSimple(c, "ROLLBACK", "object catalog: sweep");
      return s.ok() ? end : s;
    }));
    // The guard: the share of unreferenced blobs among the old ones (referenced or not).
    const int64_t n = static_cast<int64_t>(orphans.size());
    const int64_t old_total = stats.blobs - stats.young;
    if (n > o.guard_min_orphans && n > o.max_orphan_fraction * old_total) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "orphan sweep refused: the catalog (schema %s) names none of %d of the %d blobs "
          "older than %g s under %s; is this the store's catalog? Nothing was deleted",
          options_.catalog_schema, n, old_total, o.min_age_s, prefix));
    }
    // Pass 2: the deletes.
    for (const s3::ListedObject& blob : orphans) {
      if (cancelled()) return absl::CancelledError("orphan sweep cancelled");
      if (s3_->Delete(blob.key).ok()) {
        ++stats.deleted;
        stats.deleted_bytes += blob.size;
      } else {
        ++stats.failed;
      }
    }
    return stats;
  }

  absl::StatusOr<std::unique_ptr<ObjectWriter>> NewWriter(absl::string_view key,
                                                          const WriteOptions& options) override {
    RETURN_IF_ERROR(ValidateKey(key));
    return std::unique_ptr<ObjectWriter>(new S3Writer(this, std::string(key), options));
  }

  absl::StatusOr<std::unique_ptr<ObjectReader>> NewReader(absl::string_view key,
                                                          ByteRange range) override {
    RETURN_IF_ERROR(ValidateKey(key));
    RETURN_IF_ERROR(ValidateByteRange(range));
    ASSIGN_OR_RETURN(Entry e, Lookup(key));
    ASSIGN_OR_RETURN(const int64_t end, ByteRangeEnd(key, range, e.info.size));
    return std::unique_ptr<ObjectReader>(new S3Reader(s3_.get(), std::move(e), range.offset, end));
  }

  absl::StatusOr<ObjectInfo> Stat(absl::string_view key) override {
    RETURN_IF_ERROR(ValidateKey(key));
    ASSIGN_OR_RETURN(Entry e, Lookup(key));
    return e.info;
  }

  absl::StatusOr<ListResult> List(absl::string_view prefix, int page_size,
                                  absl::string_view page_token) override {
    RETURN_IF_ERROR(ValidateListArgs(prefix, page_size));
    if (!page_token.empty()) {
      RETURN_IF_ERROR(Annotate(ValidateKey(page_token), "invalid page token"));
    }
    return catalog_->With(
        [&](PGconn* c) -> absl::StatusOr<ListResult> {
          Result r = pg::Exec(c, "list",
                              {T(page_token), T(prefix), T(PrefixEnd(prefix)), I(page_size + 1)});
          if (!pg::Ok(r)) return pg::PgStatus(c, r, "object catalog: listing");
          ListResult out;
          for (int row = 0; row < PQntuples(r.get()); ++row) {
            out.objects.push_back(ReadInfo(r.get(), row, pg::Bytes(r.get(), row, 0), 1));
          }
          if (static_cast<int>(out.objects.size()) > page_size) {
            out.objects.resize(page_size);
            out.next_page_token = out.objects.back().key;
          }
          return out;
        },
        /*retry_read=*/true);
  }

  absl::Status Delete(absl::string_view key, const WriteOptions& options) override {
    RETURN_IF_ERROR(ValidateKey(key));
    RETURN_IF_ERROR(catalog_->With([&](PGconn* c) -> absl::Status {
      return pg::InTransaction(c, [&]() -> absl::Status {
        ASSIGN_OR_RETURN(std::optional<Entry> current, LockAndRead(c, key));
        RETURN_IF_ERROR(
            CheckGenerationMatch(key, current ? current->info.generation : 0, options));
        if (!current) return NotFound(key);
        RETURN_IF_ERROR(Run(c, "delete", {T(key)}, "deleting"));
        return Retire(c, current->blob);
      });
    }));
    CollectGarbage();
    return absl::OkStatus();
  }

  // The writer's second half: publishes an uploaded blob under key.
  absl::StatusOr<ObjectInfo> Publish(const std::string& key, const std::string& blob,
                                     int64_t size, const std::string& sha256,
                                     const WriteOptions& options) {
    absl::StatusOr<ObjectInfo> info = catalog_->With([&](PGconn* c) -> absl::StatusOr<ObjectInfo> {
      ObjectInfo out;
      RETURN_IF_ERROR(pg::InTransaction(c, [&]() -> absl::Status {
        ASSIGN_OR_RETURN(std::optional<Entry> current, LockAndRead(c, key));
        RETURN_IF_ERROR(
            CheckGenerationMatch(key, current ? current->info.generation : 0, options));
        const int64_t now = NowMicros();
        out.key = key;
        out.size = size;
        out.sha256 = sha256;
        out.generation = current ? std::max(now, current->info.generation + 1) : now;
        out.updated = absl::FromUnixMicros(now);
        RETURN_IF_ERROR(Run(c, current ? "update" : "insert",
                            {T(key), I(out.generation), I(size), T(sha256), I(now), T(blob)},
                            "publishing"));
        return current ? Retire(c, current->blob) : absl::OkStatus();
      }));
      return out;
    });
    if (info.ok()) CollectGarbage();
    return info;
  }

  s3::S3Client* s3() { return s3_.get(); }
  const S3ObjectStoreOptions& options() const { return options_; }

  std::string NewBlobName() const {
    // Two 64-bit random ids: collisions between blobs would overwrite another key's bytes.
    return absl::StrCat(options_.blob_prefix, "blobs/", NewId("b"), NewId("").substr(1));
  }

 private:
  static absl::Status Run(PGconn* c, const char* statement, const std::vector<pg::Param>& params,
                          absl::string_view what) {
    Result r = pg::Exec(c, statement, params);
    if (!pg::Ok(r)) return pg::PgStatus(c, r, absl::StrCat("object catalog: ", what));
    return absl::OkStatus();
  }

  static absl::StatusOr<std::optional<Entry>> Read(PGconn* c, absl::string_view key) {
    Result r = pg::Exec(c, "stat", {T(key)});
    if (!pg::Ok(r)) return pg::PgStatus(c, r, absl::StrCat("object catalog: reading ", key));
    if (PQntuples(r.get()) == 0) return std::optional<Entry>();
    Entry e;
    e.info = ReadInfo(r.get(), 0, std::string(key), 0);
    e.blob = pg::Bytes(r.get(), 0, 4);
    return std::optional<Entry>(std::move(e));
  }

  // Inside a transaction: takes the key's lock (held to COMMIT), then reads its row.
  static absl::StatusOr<std::optional<Entry>> LockAndRead(PGconn* c, absl::string_view key) {
    RETURN_IF_ERROR(Run(c, "lock", {T(key)}, "locking"));
    return Read(c, key);
  }

  absl::Status Retire(PGconn* c, const std::string& blob) const {
    const int64_t after =
        NowMicros() + static_cast<int64_t>(options_.retain_replaced_s * 1e6);
    return Run(c, "retire", {T(blob), I(after)}, "retiring a blob");
  }

  absl::StatusOr<Entry> Lookup(absl::string_view key) {
    return catalog_->With(
        [&](PGconn* c) -> absl::StatusOr<Entry> {
          ASSIGN_OR_RETURN(std::optional<Entry> e, Read(c, key));
          if (!e) return NotFound(key);
          return std::move(*e);
        },
        /*retry_read=*/true);
  }

  // After a commit or delete: a garbage pass at most once a second (every time when
  // retention is shorter), so a burst of small writes does not pay a catalog query each.
  void CollectGarbage() {
    const int64_t now = NowMicros();
    const int64_t every = std::min<int64_t>(
        1'000'000, static_cast<int64_t>(options_.retain_replaced_s * 1e6));
    int64_t last = last_garbage_pass_us_.load();
    if (now - last < every || !last_garbage_pass_us_.compare_exchange_strong(last, now)) {
      return;
    }
    DeleteRetiredBlobs();
  }

  // Deletes up to kGarbagePerPass blobs whose retention ended. Best effort: what fails now is
  // tried again by a later pass.
  void DeleteRetiredBlobs() {
    absl::StatusOr<std::vector<std::string>> due =
        catalog_->With([&](PGconn* c) -> absl::StatusOr<std::vector<std::string>> {
          Result r = pg::Exec(c, "due", {I(NowMicros()), I(kGarbagePerPass)});
          if (!pg::Ok(r)) return pg::PgStatus(c, r, "object catalog: listing retired blobs");
          std::vector<std::string> blobs;
          for (int row = 0; row < PQntuples(r.get()); ++row) {
            blobs.push_back(pg::Bytes(r.get(), row, 0));
          }
          return blobs;
        });
    if (!due.ok()) return;
    for (const std::string& blob : *due) {
      if (!s3_->Delete(blob).ok()) continue;
      catalog_
          ->With([&](PGconn* c) -> absl::Status {
            return Run(c, "forget", {T(blob)}, "forgetting a deleted blob");
          })
          .IgnoreError();
    }
  }

  // The background sweep (orphan_sweep_interval_s > 0): one pass per interval, the first
  // one interval after opening.
  void SweepEvery() {
    OrphanSweepOptions o;
    o.min_age_s = options_.orphan_min_age_s;
    o.cancel = &stop_sweeping_;
    while (!stop_.WaitForNotificationWithTimeout(
        absl::Seconds(options_.orphan_sweep_interval_s))) {
      absl::StatusOr<OrphanSweepStats> result = SweepOrphans(o);
      if (options_.on_orphan_sweep) options_.on_orphan_sweep(result);
    }
  }

  const S3ObjectStoreOptions options_;
  std::unique_ptr<s3::S3Client> s3_;
  std::unique_ptr<pg::Pool> catalog_;
  std::atomic<int64_t> last_garbage_pass_us_{0};
  CancelToken stop_sweeping_;
  absl::Notification stop_;
  std::thread sweeper_;  // last: started after, and joined before, what it uses
};

S3Writer::S3Writer(S3ObjectStore* store, std::string key, WriteOptions options)
    : store_(store),
      key_(std::move(key)),
      options_(std::move(options)),
      blob_(store->NewBlobName()) {}

S3Writer::~S3Writer() {
  // Dropped or failed before its upload was assembled: free the parts S3 stored.
  if (!upload_id_.empty() && !assembled_) {
    store_->s3()->AbortMultipartUpload(blob_, upload_id_).IgnoreError();
  }
}

absl::Status S3Writer::Append(absl::string_view data) {
  if (done_) return absl::FailedPreconditionError("writer already committed");
  RETURN_IF_ERROR(failed_);
  const int64_t part = store_->options().part_bytes;
  if (size_ + static_cast<int64_t>(data.size()) > part * s3::kMaxMultipartParts) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "object \"", key_, "\" would pass ", s3::kMaxMultipartParts, " parts of ", part,
        " bytes, the most one S3 multipart upload takes (S3ObjectStoreOptions::part_bytes)"));
  }
  hash_.Update(data);
  size_ += static_cast<int64_t>(data.size());
  while (!data.empty()) {
    // A full buffer goes out only once more bytes follow, so the last part is never empty
    // and an object of exactly part_bytes is one PUT.
    if (static_cast<int64_t>(buffer_.size()) == part) {
      failed_ = SendPart();
      RETURN_IF_ERROR(failed_);
    }
    const size_t take = std::min(data.size(), static_cast<size_t>(part) - buffer_.size());
    if (buffer_.size() + take > buffer_.capacity()) {  // grow geometrically, never past a part
      buffer_.reserve(std::min(static_cast<size_t>(part),
                               std::max(2 * buffer_.capacity(), buffer_.size() + take)));
    }
    buffer_.append(data.data(), take);
    data.remove_prefix(take);
  }
  return absl::OkStatus();
}

absl::Status S3Writer::SendPart() {
  s3::S3Client* s3 = store_->s3();
  if (upload_id_.empty()) {
    ASSIGN_OR_RETURN(upload_id_, s3->CreateMultipartUpload(blob_));
  }
  ASSIGN_OR_RETURN(std::string etag,
                   s3->UploadPart(blob_, upload_id_, static_cast<int>(etags_.size()) + 1,
                                  buffer_, Sha256Hex(buffer_)));
  etags_.push_back(std::move(etag));
  buffer_.clear();
  return absl::OkStatus();
}

absl::StatusOr<ObjectInfo> S3Writer::Commit() {
  if (done_) return absl::FailedPreconditionError("writer already committed");
  done_ = true;
  RETURN_IF_ERROR(failed_);
  const std::string sha256 = hash_.HexDigest();
  if (upload_id_.empty()) {
    RETURN_IF_ERROR(store_->s3()->Put(blob_, buffer_, sha256));
  } else {
    RETURN_IF_ERROR(SendPart());
    RETURN_IF_ERROR(store_->s3()->CompleteMultipartUpload(blob_, upload_id_, etags_));
    assembled_ = true;
  }
  std::string().swap(buffer_);
  absl::StatusOr<ObjectInfo> info = store_->Publish(key_, blob_, size_, sha256, options_);
  // A refused write (lost race, bad precondition) takes its blob back; an unknown outcome
  // (the catalog's reply lost) leaves it, as it may be the published one.
  if (!info.ok() && !absl::IsUnavailable(info.status()) &&
      !absl::IsDeadlineExceeded(info.status())) {
    store_->s3()->Delete(blob_).IgnoreError();
  }
  return info;
}

}  // namespace

absl::Status OrphanSweepOptions::Validate() const {
  if (!(min_age_s >= 0)) return absl::InvalidArgumentError("orphan sweep: min_age_s < 0");
  if (!(max_orphan_fraction >= 0 && max_orphan_fraction <= 1)) {
    return absl::InvalidArgumentError("orphan sweep: max_orphan_fraction must be in [0, 1]");
  }
  if (guard_min_orphans < 0) {
    return absl::InvalidArgumentError("orphan sweep: guard_min_orphans < 0");
  }
  if (page_size < 1 || page_size > 1000) {
    return absl::InvalidArgumentError("orphan sweep: page_size must be in 1..1000");
  }
  if (max_deletes < 1) return absl::InvalidArgumentError("orphan sweep: max_deletes < 1");
  return absl::OkStatus();
}

absl::StatusOr<OrphanSweepStats> SweepOrphanBlobs(ObjectStore& store,
                                                  const OrphanSweepOptions& options) {
  auto* s3 = dynamic_cast<S3ObjectStore*>(&store);
  if (s3 == nullptr) {
    return absl::InvalidArgumentError("the orphan sweep is for S3 object stores only");
  }
  return s3->SweepOrphans(options);
}

absl::Status S3ObjectStoreOptions::Validate() const {
  RETURN_IF_ERROR(s3.Validate());
  if (!blob_prefix.empty()) {
    if (blob_prefix.back() != '/') {
      return absl::InvalidArgumentError(
          absl::StrCat("blob_prefix \"", blob_prefix, "\" must end in '/'"));
    }
    RETURN_IF_ERROR(Annotate(ValidateKey(blob_prefix.substr(0, blob_prefix.size() - 1)),
                             "blob_prefix"));
  }
  if (catalog_conninfo.empty()) {
    return absl::InvalidArgumentError(
        "the S3 object store needs a PostgreSQL catalog: set catalog_conninfo");
  }
  if (!(retain_replaced_s >= 0)) return absl::InvalidArgumentError("retain_replaced_s < 0");
  if (part_bytes < s3::kMinPartBytes || part_bytes > s3::kMaxPartBytes) {
    return absl::InvalidArgumentError(absl::StrCat("part_bytes = ", part_bytes, " must be in [",
                                                   s3::kMinPartBytes, ", ", s3::kMaxPartBytes,
                                                   "] (S3's part sizes)"));
  }
  if (!(orphan_sweep_interval_s >= 0) || !(orphan_min_age_s >= 0)) {
    return absl::InvalidArgumentError("orphan_sweep_interval_s and orphan_min_age_s must be >= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ObjectStore>> OpenS3ObjectStore(
    const S3ObjectStoreOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(std::unique_ptr<s3::S3Client> s3, s3::S3Client::Create(options.s3));
  if (options.create_bucket) RETURN_IF_ERROR(s3->CreateBucket());
  pg::PoolOptions po;
  po.conninfo = options.catalog_conninfo;
  po.schema = options.catalog_schema;
  po.pool_size = options.catalog_pool_size;
  po.what = "object catalog";
  pg::SchemaSpec spec;
  spec.version_table = "objects_schema_version";
  spec.supported_version = kCatalogVersion;
  spec.ddl_v1 = CatalogV1;
  ASSIGN_OR_RETURN(std::unique_ptr<pg::Pool> catalog,
                   pg::Pool::Open(po, spec, CatalogStatements()));
  return std::unique_ptr<ObjectStore>(
      new S3ObjectStore(options, std::move(s3), std::move(catalog)));
}

}  // namespace avatar

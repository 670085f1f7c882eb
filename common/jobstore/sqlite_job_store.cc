// SQLite JobStore: one connection per store object guarded by a mutex, prepared statements,
// optimistic updates via "UPDATE ... WHERE version = ?".
#include "common/jobstore/sqlite_job_store.h"

#include <sqlite3.h>

#include <algorithm>
#include <optional>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/jobstore/job_store_util.h"
#include "common/jobstore/sqlite_util.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

using sqlite_internal::Exec;
using sqlite_internal::ScopedReset;
using sqlite_internal::SqliteStatus;
using sqlite_internal::Statement;

// Version 1 schema. UNIQUE(kind, id) is the primary lookup; the partial index makes alt_key
// (idempotency key) unique per (kind, tenant) only when set; the list indexes match the
// List/ListByState orderings so pages are index range scans.
constexpr const char* kSchemaV1 = R"sql(
CREATE TABLE records (
  kind TEXT NOT NULL,
  id TEXT NOT NULL,
  tenant TEXT NOT NULL,
  alt_key TEXT NOT NULL DEFAULT '',
  state TEXT NOT NULL,
  data BLOB NOT NULL,
  version INTEGER NOT NULL,
  create_time_us INTEGER NOT NULL,
  update_time_us INTEGER NOT NULL,
  UNIQUE (kind, id)
);
CREATE UNIQUE INDEX records_alt_key ON records (kind, tenant, alt_key) WHERE alt_key != '';
CREATE INDEX records_by_tenant_time ON records (kind, tenant, create_time_us, id);
CREATE INDEX records_by_time ON records (kind, create_time_us, id);
CREATE INDEX records_by_state ON records (kind, state);
)sql";

#define RECORD_COLUMNS \
  "kind, id, tenant, alt_key, state, data, version, create_time_us, update_time_us"

Record ReadRecord(const Statement& s) {
  Record r;
  r.kind = s.ColumnText(0);
  r.id = s.ColumnText(1);
  r.tenant = s.ColumnText(2);
  r.alt_key = s.ColumnText(3);
  r.state = s.ColumnText(4);
  r.data = s.ColumnBlob(5);
  r.version = s.ColumnInt64(6);
  r.create_time_us = s.ColumnInt64(7);
  r.update_time_us = s.ColumnInt64(8);
  return r;
}

absl::Status NotFound(absl::string_view kind, absl::string_view id) {
  return RecordNotFoundError(kind, id);
}

class SqliteJobStore : public JobStore {
 public:
  explicit SqliteJobStore(sqlite3* db) : connection_{db}, db_(db) {}

  absl::Status PrepareStatements() ABSL_NO_THREAD_SAFETY_ANALYSIS {
    RETURN_IF_ERROR(insert_.Prepare(db_,
        "INSERT INTO records (" RECORD_COLUMNS ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, 1, ?7, ?7)"));
    RETURN_IF_ERROR(get_.Prepare(db_,
        "SELECT " RECORD_COLUMNS " FROM records WHERE kind = ?1 AND id = ?2"));
    RETURN_IF_ERROR(get_by_alt_.Prepare(db_,
        "SELECT " RECORD_COLUMNS " FROM records"
        " WHERE kind = ?1 AND tenant = ?2 AND alt_key = ?3 AND alt_key != ''"));
    RETURN_IF_ERROR(update_.Prepare(db_,
        "UPDATE records SET state = ?1, data = ?2, version = version + 1, update_time_us = ?3"
        " WHERE kind = ?4 AND id = ?5 AND version = ?6 AND (?7 = '' OR tenant = ?7)"
        " RETURNING " RECORD_COLUMNS));
    RETURN_IF_ERROR(delete_.Prepare(db_,
        "DELETE FROM records WHERE kind = ?1 AND id = ?2 AND (?3 = '' OR tenant = ?3)"));
    // Row-value comparison keeps "after the cursor" an index range scan.
    RETURN_IF_ERROR(list_tenant_.Prepare(db_,
        "SELECT " RECORD_COLUMNS " FROM records WHERE kind = ?1 AND tenant = ?2"
        " AND (create_time_us, id) < (?3, ?4) ORDER BY create_time_us DESC, id DESC LIMIT ?5"));
    RETURN_IF_ERROR(list_any_.Prepare(db_,
        "SELECT " RECORD_COLUMNS " FROM records WHERE kind = ?1"
        " AND (create_time_us, id) < (?3, ?4) ORDER BY create_time_us DESC, id DESC LIMIT ?5"));
    RETURN_IF_ERROR(by_state_.Prepare(db_,
        "SELECT " RECORD_COLUMNS " FROM records WHERE kind = ?1 AND state = ?2"));
    return absl::OkStatus();
  }

  absl::StatusOr<Record> Create(const Record& record) override {
    RETURN_IF_ERROR(ValidateRecordForCreate(record));
    absl::MutexLock lock(&mu_);
    const int64_t now_us = clock_.NextMicros();
    ScopedReset reset(&insert_);
    insert_.BindText(1, record.kind);
    insert_.BindText(2, record.id);
    insert_.BindText(3, record.tenant);
    insert_.BindText(4, record.alt_key);
    insert_.BindText(5, record.state);
    insert_.BindBlob(6, record.data);
    insert_.BindInt64(7, now_us);
    absl::StatusOr<bool> step = insert_.Step();
    if (!step.ok()) {
      if (insert_.last_rc() == SQLITE_CONSTRAINT_UNIQUE) {
        // Which constraint: SQLite names the columns, e.g. "records.kind, records.tenant,
        // records.alt_key" for the alt-key index.
        if (std::string(sqlite3_errmsg(db_)).find("alt_key") != std::string::npos) {
          return AltKeyExistsError(record);
        }
        return RecordExistsError(record);
      }
      return step.status();
    }
    return CreatedRecord(record, now_us);
  }

  absl::StatusOr<Record> Get(absl::string_view kind, absl::string_view id,
                             absl::string_view tenant) override {
    absl::MutexLock lock(&mu_);
    ASSIGN_OR_RETURN(std::optional<Record> record, GetLocked(kind, id));
    // Another tenant's record reads as missing so ids of other tenants cannot be probed.
    if (!record.has_value() || (!tenant.empty() && record->tenant != tenant)) {
      return NotFound(kind, id);
    }
    return std::move(*record);
  }

  absl::StatusOr<Record> GetByAltKey(absl::string_view kind, absl::string_view tenant,
                                     absl::string_view alt_key) override {
    if (alt_key.empty()) return absl::InvalidArgumentError("GetByAltKey: alt_key is empty");
    absl::MutexLock lock(&mu_);
    ScopedReset reset(&get_by_alt_);
    get_by_alt_.BindText(1, kind);
    get_by_alt_.BindText(2, tenant);
    get_by_alt_.BindText(3, alt_key);
    ASSIGN_OR_RETURN(bool row, get_by_alt_.Step());
    if (!row) {
      return AltKeyNotFoundError(kind, tenant, alt_key);
    }
    return ReadRecord(get_by_alt_);
  }

  absl::StatusOr<Record> Update(const Record& record) override {
    RETURN_IF_ERROR(ValidateRecordForUpdate(record));
    absl::MutexLock lock(&mu_);
    {
      ScopedReset reset(&update_);
      update_.BindText(1, record.state);
      update_.BindBlob(2, record.data);
      update_.BindInt64(3, clock_.NextMicros());
      update_.BindText(4, record.kind);
      update_.BindText(5, record.id);
      update_.BindInt64(6, record.version);
      update_.BindText(7, record.tenant);
      ASSIGN_OR_RETURN(bool row, update_.Step());
      if (row) {
        Record updated = ReadRecord(update_);
        // RETURNING rows are produced before the statement finishes; step to completion so
        // the write is committed before we report success.
        ASSIGN_OR_RETURN(bool more, update_.Step());
        (void)more;
        return updated;
      }
    }
    // Nothing matched: missing (or another tenant's), or a stale version.
    ASSIGN_OR_RETURN(std::optional<Record> current, GetLocked(record.kind, record.id));
    if (!current.has_value() || (!record.tenant.empty() && current->tenant != record.tenant)) {
      return NotFound(record.kind, record.id);
    }
    return VersionConflictError(record.kind, record.id, current->version, record.version);
  }

  absl::Status Delete(absl::string_view kind, absl::string_view id,
                      absl::string_view tenant) override {
    absl::MutexLock lock(&mu_);
    ScopedReset reset(&delete_);
    delete_.BindText(1, kind);
    delete_.BindText(2, id);
    delete_.BindText(3, tenant);
    ASSIGN_OR_RETURN(bool row, delete_.Step());
    (void)row;
    if (sqlite3_changes(db_) == 0) return NotFound(kind, id);
    return absl::OkStatus();
  }

  absl::StatusOr<RecordPage> List(absl::string_view kind, absl::string_view tenant,
                                  int page_size, absl::string_view page_token) override {
    ASSIGN_OR_RETURN(const ListCursor cursor, StartList(kind, tenant, page_size, page_token));
    absl::MutexLock lock(&mu_);
    Statement& s = tenant.empty() ? list_any_ : list_tenant_;
    ScopedReset reset(&s);
    s.BindText(1, kind);
    if (!tenant.empty()) s.BindText(2, tenant);
    s.BindInt64(3, cursor.create_time_us);
    // First page: (INT64_MAX, "") sorts after every real row except INT64_MAX itself, which
    // the clock never reaches.
    s.BindText(4, cursor.id);
    s.BindInt64(5, page_size + 1);  // one extra row tells whether another page exists
    std::vector<Record> records;
    while (true) {
      ASSIGN_OR_RETURN(bool row, s.Step());
      if (!row) break;
      records.push_back(ReadRecord(s));
    }
    return FinishList(kind, tenant, page_size, std::move(records));
  }

  absl::StatusOr<std::vector<Record>> ListByState(
      absl::string_view kind, const std::vector<std::string>& states) override {
    std::vector<Record> out;
    absl::MutexLock lock(&mu_);
    for (const std::string& state : states) {
      ScopedReset reset(&by_state_);
      by_state_.BindText(1, kind);
      by_state_.BindText(2, state);
      while (true) {
        ASSIGN_OR_RETURN(bool row, by_state_.Step());
        if (!row) break;
        out.push_back(ReadRecord(by_state_));
      }
    }
    SortNewestFirstUnique(&out);
    return out;
  }

 private:
  absl::StatusOr<std::optional<Record>> GetLocked(absl::string_view kind, absl::string_view id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    ScopedReset reset(&get_);
    get_.BindText(1, kind);
    get_.BindText(2, id);
    ASSIGN_OR_RETURN(bool row, get_.Step());
    if (!row) return std::optional<Record>();
    return std::optional<Record>(ReadRecord(get_));
  }

  // Closes the connection; declared first so it is destroyed after (and the statements are
  // finalized before) it.
  struct Connection {
    sqlite3* db;
    ~Connection() { sqlite3_close_v2(db); }
  };
  Connection connection_;
  absl::Mutex mu_;
  sqlite3* const db_;
  StoreClock clock_;
  Statement insert_ ABSL_GUARDED_BY(mu_);
  Statement get_ ABSL_GUARDED_BY(mu_);
  Statement get_by_alt_ ABSL_GUARDED_BY(mu_);
  Statement update_ ABSL_GUARDED_BY(mu_);
  Statement delete_ ABSL_GUARDED_BY(mu_);
  Statement list_tenant_ ABSL_GUARDED_BY(mu_);
  Statement list_any_ ABSL_GUARDED_BY(mu_);
  Statement by_state_ ABSL_GUARDED_BY(mu_);
};

// Reads one text value, e.g. from "PRAGMA journal_mode=WAL".
absl::StatusOr<std::string> QueryText(sqlite3* db, const char* sql) {
  Statement s;
  RETURN_IF_ERROR(s.Prepare(db, sql));
  ASSIGN_OR_RETURN(bool row, s.Step());
  if (!row) return std::string();
  return s.ColumnText(0);
}

absl::Status EnsureSchema(sqlite3* db, const std::string& path) {
  // IMMEDIATE: two processes opening a fresh file at once must not both create tables.
  RETURN_IF_ERROR(Exec(db, "BEGIN IMMEDIATE"));
  auto schema = [&]() -> absl::Status {
    RETURN_IF_ERROR(
        Exec(db, "CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL)"));
    ASSIGN_OR_RETURN(std::string version_text,
                     QueryText(db, "SELECT MAX(version) FROM schema_version"));
    if (version_text.empty()) {
      RETURN_IF_ERROR(Exec(db, kSchemaV1));
      return Exec(db, "INSERT INTO schema_version (version) VALUES (1)");
    }
    const int64_t version = std::stoll(version_text);
    if (version > kSqliteJobStoreSchemaVersion) {
      return absl::FailedPreconditionError(absl::StrCat(
          "job store ", path, " has schema version ", version, ", newer than the ",
          kSqliteJobStoreSchemaVersion, " this binary supports; run a newer binary"));
    }
    // Migrations from older versions go here when version 2 exists.
    return absl::OkStatus();
  }();
  if (!schema.ok()) {
    Exec(db, "ROLLBACK").IgnoreError();
    return schema;
  }
  return Exec(db, "COMMIT");
}

}  // namespace

absl::Status SqliteJobStoreOptions::Validate() const {
  if (path.empty()) {
    return absl::InvalidArgumentError("SqliteJobStoreOptions.path is empty; set a file path");
  }
  if (path == ":memory:" || path.rfind("file:", 0) == 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "SqliteJobStoreOptions.path \"", path,
        "\" is not a plain file path; WAL needs a file (use NewMemoryJobStore for memory)"));
  }
  if (busy_timeout_ms < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("SqliteJobStoreOptions.busy_timeout_ms ", busy_timeout_ms, " is < 0"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<JobStore>> OpenSqliteJobStore(
    const SqliteJobStoreOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  sqlite3* db = nullptr;
  // NOMUTEX: the store serializes use of its connection with its own mutex.
  const int rc = sqlite3_open_v2(options.path.c_str(), &db,
                                 SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE |
                                     SQLITE_OPEN_NOMUTEX,
                                 nullptr);
  if (rc != SQLITE_OK) {
    absl::Status status = SqliteStatus(db, rc, absl::StrCat("opening job store ", options.path));
    sqlite3_close_v2(db);
    return status;
  }
  auto store = std::make_unique<SqliteJobStore>(db);  // owns db from here on
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, options.busy_timeout_ms);
  ASSIGN_OR_RETURN(std::string mode, QueryText(db, "PRAGMA journal_mode=WAL"));
  if (absl::AsciiStrToLower(mode) != "wal") {
    return absl::FailedPreconditionError(absl::StrCat(
        "job store ", options.path, " cannot use WAL journaling (journal_mode is \"", mode,
        "\"); put it on a local filesystem"));
  }
  // In WAL mode synchronous=NORMAL fsyncs only at checkpoints, not on every commit: a
  // committed write survives an application crash and the database never corrupts; only a
  // power loss/OS crash may roll back the last few transactions. Job records are re-derivable
  // (stages are idempotent and resumable), so ~10x faster commits are worth that.
  RETURN_IF_ERROR(Exec(db, "PRAGMA synchronous=NORMAL"));
  RETURN_IF_ERROR(EnsureSchema(db, options.path));
  RETURN_IF_ERROR(store->PrepareStatements());
  return std::unique_ptr<JobStore>(std::move(store));
}

}  // namespace avatar

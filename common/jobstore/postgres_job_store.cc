// PostgreSQL JobStore: a fixed pool of libpq connections, each with the store's statements
// prepared, parameters sent as text (bytea as binary) and results read in binary format.
#include "common/jobstore/postgres_job_store.h"

#include <endian.h>
#include <libpq-fe.h>

#include <cstring>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/mutex.h"
#include "common/jobstore/job_store_util.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

// Type OIDs of the parameters (pg_type.h is a server header; these values are fixed).
constexpr Oid kText = 25;
constexpr Oid kBytea = 17;
constexpr Oid kInt8 = 20;

struct ResultDeleter {
  void operator()(PGresult* r) const { PQclear(r); }
};
using Result = std::unique_ptr<PGresult, ResultDeleter>;
struct ConnDeleter {
  void operator()(PGconn* c) const { PQfinish(c); }
};
using Conn = std::unique_ptr<PGconn, ConnDeleter>;

std::string Trimmed(const char* message) {
  return std::string(absl::StripTrailingAsciiWhitespace(message == nullptr ? "" : message));
}

// Where a connection points, for messages (never the password).
std::string Describe(PGconn* c) {
  const char* host = PQhost(c);
  const char* port = PQport(c);
  const char* db = PQdb(c);
  const char* user = PQuser(c);
  return absl::StrCat("PostgreSQL at ", host ? host : "?", ":", port ? port : "?",
                      " (database \"", db ? db : "?", "\", user \"", user ? user : "?", "\")");
}

bool Ok(const Result& r) {
  const ExecStatusType s = r ? PQresultStatus(r.get()) : PGRES_FATAL_ERROR;
  return s == PGRES_COMMAND_OK || s == PGRES_TUPLES_OK;
}

std::string SqlState(const Result& r) {
  const char* s = r ? PQresultErrorField(r.get(), PG_DIAG_SQLSTATE) : nullptr;
  return s ? s : "";
}

// A failed statement as a status: lost connections and server shutdown or overload are
// UNAVAILABLE (retryable), statement_timeout is DEADLINE_EXCEEDED, serialization failures
// ABORTED, anything else INTERNAL.
absl::Status PgStatus(PGconn* c, const Result& r, absl::string_view what) {
  std::string message = Trimmed(r ? PQresultErrorMessage(r.get()) : nullptr);
  if (message.empty()) message = Trimmed(PQerrorMessage(c));
  const std::string text = absl::StrCat("job store: ", what, ": ", message);
  const std::string state = SqlState(r);
  if (PQstatus(c) != CONNECTION_OK || absl::StartsWith(state, "08") ||
      absl::StartsWith(state, "53") || absl::StartsWith(state, "57P")) {
    return absl::UnavailableError(absl::StrCat(text, " (", Describe(c), "; retry)"));
  }
  if (state == "57014") return absl::DeadlineExceededError(text);
  if (state == "40001" || state == "40P01") return absl::AbortedError(text);
  return absl::InternalError(text);
}

// A parameter in text format, or bytea in binary.
struct Param {
  std::string value;
  bool binary = false;
};
Param T(absl::string_view s) { return {std::string(s)}; }
Param I(int64_t v) { return {absl::StrCat(v)}; }
Param B(absl::string_view s) { return {std::string(s), true}; }

Result Exec(PGconn* c, const char* statement, const std::vector<Param>& params) {
  std::vector<const char*> values;
  std::vector<int> lengths, formats;
  for (const Param& p : params) {
    values.push_back(p.value.data());
    lengths.push_back(static_cast<int>(p.value.size()));
    formats.push_back(p.binary ? 1 : 0);
  }
  return Result(PQexecPrepared(c, statement, static_cast<int>(params.size()), values.data(),
                               lengths.data(), formats.data(), /*resultFormat=*/1));
}

absl::Status ExecSimple(PGconn* c, const std::string& sql, absl::string_view what) {
  Result r(PQexec(c, sql.c_str()));
  if (!Ok(r)) return PgStatus(c, r, what);
  return absl::OkStatus();
}

std::string Bytes(const PGresult* r, int row, int col) {
  return std::string(PQgetvalue(r, row, col), PQgetlength(r, row, col));
}

int64_t Int64(const PGresult* r, int row, int col) {
  uint64_t big_endian = 0;
  std::memcpy(&big_endian, PQgetvalue(r, row, col), sizeof(big_endian));
  return static_cast<int64_t>(be64toh(big_endian));
}

#define RECORD_COLUMNS \
  "kind, id, tenant, alt_key, state, data, version, create_time_us, update_time_us"

Record ReadRecord(const PGresult* r, int row) {
  Record out;
  out.kind = Bytes(r, row, 0);
  out.id = Bytes(r, row, 1);
  out.tenant = Bytes(r, row, 2);
  out.alt_key = Bytes(r, row, 3);
  out.state = Bytes(r, row, 4);
  out.data = Bytes(r, row, 5);
  out.version = Int64(r, row, 6);
  out.create_time_us = Int64(r, row, 7);
  out.update_time_us = Int64(r, row, 8);
  return out;
}

std::vector<Record> ReadRecords(const Result& r) {
  std::vector<Record> out;
  for (int row = 0; row < PQntuples(r.get()); ++row) out.push_back(ReadRecord(r.get(), row));
  return out;
}

struct StatementSpec {
  const char* name;
  const char* sql;
  std::vector<Oid> types;
};

// The same statements as the SQLite store; "C" collation (in the schema) makes id order
// bytewise, as List's page cursor assumes.
const std::vector<StatementSpec>& Statements() {
  static const auto* specs = new std::vector<StatementSpec>{
      {"insert",
       "INSERT INTO records (" RECORD_COLUMNS ") VALUES ($1, $2, $3, $4, $5, $6, 1, $7, $7)",
       {kText, kText, kText, kText, kText, kBytea, kInt8}},
      {"get", "SELECT " RECORD_COLUMNS " FROM records WHERE kind = $1 AND id = $2",
       {kText, kText}},
      {"get_by_alt",
       "SELECT " RECORD_COLUMNS " FROM records"
       " WHERE kind = $1 AND tenant = $2 AND alt_key = $3 AND alt_key <> ''",
       {kText, kText, kText}},
      {"update",
       "UPDATE records SET state = $1, data = $2, version = version + 1, update_time_us = $3"
       " WHERE kind = $4 AND id = $5 AND version = $6 AND ($7 = '' OR tenant = $7)"
       " RETURNING " RECORD_COLUMNS,
       {kText, kBytea, kInt8, kText, kText, kInt8, kText}},
      {"delete", "DELETE FROM records WHERE kind = $1 AND id = $2 AND ($3 = '' OR tenant = $3)",
       {kText, kText, kText}},
      {"list_tenant",
       "SELECT " RECORD_COLUMNS " FROM records WHERE kind = $1 AND tenant = $2"
       " AND (create_time_us, id) < ($3, $4) ORDER BY create_time_us DESC, id DESC LIMIT $5",
       {kText, kText, kInt8, kText, kInt8}},
      {"list_any",
       "SELECT " RECORD_COLUMNS " FROM records WHERE kind = $1"
       " AND (create_time_us, id) < ($2, $3) ORDER BY create_time_us DESC, id DESC LIMIT $4",
       {kText, kInt8, kText, kInt8}},
      {"by_state", "SELECT " RECORD_COLUMNS " FROM records WHERE kind = $1 AND state = $2",
       {kText, kText}},
  };
  return *specs;
}

// Version 1 schema, tables qualified by the schema name.
std::string SchemaV1(const std::string& s) {
  return absl::StrCat(
      "CREATE TABLE ", s, ".records (",
      " kind TEXT COLLATE \"C\" NOT NULL, id TEXT COLLATE \"C\" NOT NULL,"
      " tenant TEXT COLLATE \"C\" NOT NULL, alt_key TEXT COLLATE \"C\" NOT NULL DEFAULT '',"
      " state TEXT COLLATE \"C\" NOT NULL, data BYTEA NOT NULL, version BIGINT NOT NULL,"
      " create_time_us BIGINT NOT NULL, update_time_us BIGINT NOT NULL,"
      " CONSTRAINT records_pkey PRIMARY KEY (kind, id));"
      "CREATE UNIQUE INDEX records_alt_key ON ", s,
      ".records (kind, tenant, alt_key) WHERE alt_key <> '';"
      "CREATE INDEX records_by_tenant_time ON ", s,
      ".records (kind, tenant, create_time_us, id);"
      "CREATE INDEX records_by_time ON ", s, ".records (kind, create_time_us, id);"
      "CREATE INDEX records_by_state ON ", s, ".records (kind, state);"
      "INSERT INTO ", s, ".schema_version (version) VALUES (1);");
}

// Any fixed 64-bit key: serialises schema creation among every process using the database.
constexpr int64_t kSchemaLockKey = 0x61766174'6a6f6273;  // "avatjobs"

absl::Status EnsureSchema(PGconn* c, const std::string& schema) {
  RETURN_IF_ERROR(ExecSimple(c, "BEGIN", "starting the schema transaction"));
  auto body = [&]() -> absl::Status {
    RETURN_IF_ERROR(ExecSimple(c, absl::StrCat("SELECT pg_advisory_xact_lock(", kSchemaLockKey,
                                               ")"),
                               "locking the schema"));
    RETURN_IF_ERROR(ExecSimple(c, absl::StrCat("CREATE SCHEMA IF NOT EXISTS ", schema),
                               absl::StrCat("creating schema ", schema)));
    RETURN_IF_ERROR(ExecSimple(
        c, absl::StrCat("CREATE TABLE IF NOT EXISTS ", schema,
                        ".schema_version (version INTEGER NOT NULL)"),
        "creating schema_version"));
    Result r(PQexec(c, absl::StrCat("SELECT MAX(version) FROM ", schema, ".schema_version")
                           .c_str()));
    if (!Ok(r)) return PgStatus(c, r, "reading the schema version");
    if (PQgetisnull(r.get(), 0, 0)) {
      return ExecSimple(c, SchemaV1(schema), absl::StrCat("creating the tables in ", schema));
    }
    const int64_t version = std::stoll(PQgetvalue(r.get(), 0, 0));
    if (version > kPostgresJobStoreSchemaVersion) {
      return absl::FailedPreconditionError(absl::StrCat(
          "job store schema ", schema, " on ", Describe(c), " has schema version ", version,
          ", newer than the ", kPostgresJobStoreSchemaVersion,
          " this binary supports; run a newer binary"));
    }
    // Migrations from older versions go here when version 2 exists.
    return absl::OkStatus();
  }();
  if (!body.ok()) {
    ExecSimple(c, "ROLLBACK", "rolling back").IgnoreError();
    return body;
  }
  return ExecSimple(c, "COMMIT", "committing the schema");
}

absl::StatusOr<Conn> Connect(const PostgresJobStoreOptions& o) {
  const std::string timeout = absl::StrCat(o.connect_timeout_s);
  // Keywords after the expanded dbname override what the conninfo says.
  const char* keys[] = {"dbname", "connect_timeout", "application_name", nullptr};
  const char* values[] = {o.conninfo.c_str(), timeout.c_str(), "avatard", nullptr};
  Conn c(PQconnectdbParams(keys, values, /*expand_dbname=*/1));
  if (c == nullptr) return absl::ResourceExhaustedError("libpq could not allocate a connection");
  if (PQstatus(c.get()) != CONNECTION_OK) {
    return absl::UnavailableError(absl::StrCat("cannot connect to the job store, ",
                                               Describe(c.get()), ": ",
                                               Trimmed(PQerrorMessage(c.get()))));
  }
  // CREATE ... IF NOT EXISTS raises NOTICEs; libpq would print them on stderr.
  PQsetNoticeProcessor(c.get(), [](void*, const char*) {}, nullptr);
  return c;
}

// Per-connection settings and statements, after EnsureSchema has run once.
absl::Status PrepareSession(PGconn* c, const PostgresJobStoreOptions& o) {
  RETURN_IF_ERROR(ExecSimple(c,
                             absl::StrCat("SET statement_timeout = ", o.statement_timeout_ms,
                                          "; SET search_path TO ", o.schema),
                             "configuring the session"));
  for (const StatementSpec& s : Statements()) {
    Result r(PQprepare(c, s.name, s.sql, static_cast<int>(s.types.size()), s.types.data()));
    if (!Ok(r)) return PgStatus(c, r, absl::StrCat("preparing ", s.name));
  }
  return absl::OkStatus();
}

class PostgresJobStore : public JobStore {
 public:
  PostgresJobStore(PostgresJobStoreOptions options, std::vector<Conn> connections)
      : options_(std::move(options)), slots_(connections.size()) {
    for (size_t i = 0; i < connections.size(); ++i) {
      slots_[i] = std::move(connections[i]);
      free_.push_back(static_cast<int>(i));
    }
  }

  absl::StatusOr<Record> Create(const Record& record) override {
    RETURN_IF_ERROR(ValidateRecordForCreate(record));
    return WithConnection([&](PGconn* c) -> absl::StatusOr<Record> {
      const int64_t now_us = clock_.NextMicros();
      Result r = Exec(c, "insert",
                      {T(record.kind), T(record.id), T(record.tenant), T(record.alt_key),
                       T(record.state), B(record.data), I(now_us)});
      if (!Ok(r)) {
        if (SqlState(r) == "23505") {  // unique_violation: which constraint
          const char* constraint = PQresultErrorField(r.get(), PG_DIAG_CONSTRAINT_NAME);
          if (constraint != nullptr && std::strcmp(constraint, "records_alt_key") == 0) {
            return AltKeyExistsError(record);
          }
          return RecordExistsError(record);
        }
        return PgStatus(c, r, absl::StrCat("creating ", record.kind, " ", record.id));
      }
      Record stored = record;
      stored.version = 1;
      stored.create_time_us = now_us;
      stored.update_time_us = now_us;
      return stored;
    });
  }

  absl::StatusOr<Record> Get(absl::string_view kind, absl::string_view id,
                             absl::string_view tenant) override {
    return WithConnection([&](PGconn* c) -> absl::StatusOr<Record> {
      ASSIGN_OR_RETURN(std::vector<Record> rows, Query(c, "get", {T(kind), T(id)}));
      // Another tenant's record reads as missing so ids of other tenants cannot be probed.
      if (rows.empty() || (!tenant.empty() && rows[0].tenant != tenant)) {
        return RecordNotFoundError(kind, id);
      }
      return std::move(rows[0]);
    }, /*retry_read=*/true);
  }

  absl::StatusOr<Record> GetByAltKey(absl::string_view kind, absl::string_view tenant,
                                     absl::string_view alt_key) override {
    if (alt_key.empty()) return absl::InvalidArgumentError("GetByAltKey: alt_key is empty");
    return WithConnection([&](PGconn* c) -> absl::StatusOr<Record> {
      ASSIGN_OR_RETURN(std::vector<Record> rows,
                       Query(c, "get_by_alt", {T(kind), T(tenant), T(alt_key)}));
      if (rows.empty()) return AltKeyNotFoundError(kind, tenant, alt_key);
      return std::move(rows[0]);
    }, /*retry_read=*/true);
  }

  absl::StatusOr<Record> Update(const Record& record) override {
    RETURN_IF_ERROR(ValidateRecordForUpdate(record));
    return WithConnection([&](PGconn* c) -> absl::StatusOr<Record> {
      ASSIGN_OR_RETURN(std::vector<Record> rows,
                       Query(c, "update",
                             {T(record.state), B(record.data), I(clock_.NextMicros()),
                              T(record.kind), T(record.id), I(record.version),
                              T(record.tenant)}));
      if (!rows.empty()) return std::move(rows[0]);
      // Nothing matched: missing (or another tenant's), or a stale version.
      ASSIGN_OR_RETURN(std::vector<Record> current,
                       Query(c, "get", {T(record.kind), T(record.id)}));
      if (current.empty() || (!record.tenant.empty() && current[0].tenant != record.tenant)) {
        return RecordNotFoundError(record.kind, record.id);
      }
      return VersionConflictError(record.kind, record.id, current[0].version, record.version);
    });
  }

  absl::Status Delete(absl::string_view kind, absl::string_view id,
                      absl::string_view tenant) override {
    return WithConnection([&](PGconn* c) -> absl::Status {
      Result r = Exec(c, "delete", {T(kind), T(id), T(tenant)});
      if (!Ok(r)) return PgStatus(c, r, absl::StrCat("deleting ", kind, " ", id));
      if (std::strcmp(PQcmdTuples(r.get()), "0") == 0) return RecordNotFoundError(kind, id);
      return absl::OkStatus();
    });
  }

  absl::StatusOr<RecordPage> List(absl::string_view kind, absl::string_view tenant,
                                  int page_size, absl::string_view page_token) override {
    RETURN_IF_ERROR(ValidateListPageSize(page_size));
    // First page: (INT64_MAX, "") sorts after every row the clock can write.
    ListCursor cursor{INT64_MAX, ""};
    if (!page_token.empty()) {
      ASSIGN_OR_RETURN(cursor, DecodePageToken(page_token, kind, tenant));
    }
    return WithConnection([&](PGconn* c) -> absl::StatusOr<RecordPage> {
      const int64_t limit = page_size + 1;  // one extra row tells whether another page exists
      RecordPage page;
      if (tenant.empty()) {
        ASSIGN_OR_RETURN(page.records,
                         Query(c, "list_any",
                               {T(kind), I(cursor.create_time_us), T(cursor.id), I(limit)}));
      } else {
        ASSIGN_OR_RETURN(page.records, Query(c, "list_tenant",
                                             {T(kind), T(tenant), I(cursor.create_time_us),
                                              T(cursor.id), I(limit)}));
      }
      if (static_cast<int>(page.records.size()) > page_size) {
        page.records.resize(page_size);
        page.next_page_token = EncodePageToken(
            kind, tenant, {page.records.back().create_time_us, page.records.back().id});
      }
      return page;
    }, /*retry_read=*/true);
  }

  absl::StatusOr<std::vector<Record>> ListByState(
      absl::string_view kind, const std::vector<std::string>& states) override {
    return WithConnection([&](PGconn* c) -> absl::StatusOr<std::vector<Record>> {
      std::vector<Record> out;
      for (const std::string& state : states) {
        ASSIGN_OR_RETURN(std::vector<Record> rows, Query(c, "by_state", {T(kind), T(state)}));
        for (Record& r : rows) out.push_back(std::move(r));
      }
      SortNewestFirstUnique(&out);
      return out;
    }, /*retry_read=*/true);
  }

 private:
  static absl::StatusOr<std::vector<Record>> Query(PGconn* c, const char* statement,
                                                   const std::vector<Param>& params) {
    Result r = Exec(c, statement, params);
    if (!Ok(r)) return PgStatus(c, r, statement);
    return ReadRecords(r);
  }

  // Runs fn on a leased connection, re-opening it first if it broke on an earlier call. A
  // read (`retry_read`) that fails because its connection broke runs once more on a fresh
  // one: after a database restart every pooled connection is stale, and the first use is
  // what finds out. A write is not repeated (it may have committed before the reply was
  // lost); it fails with UNAVAILABLE.
  template <typename Fn>
  auto WithConnection(Fn&& fn, bool retry_read = false)
      -> decltype(fn(static_cast<PGconn*>(nullptr))) {
    int slot;
    {
      absl::MutexLock lock(&mu_);
      mu_.Await(absl::Condition(
          +[](std::vector<int>* free) { return !free->empty(); }, &free_));
      slot = free_.back();
      free_.pop_back();
    }
    struct Return {
      PostgresJobStore* store;
      int slot;
      ~Return() {
        absl::MutexLock lock(&store->mu_);
        store->free_.push_back(slot);
      }
    } give_back{this, slot};
    Conn& conn = slots_[slot];  // this thread's alone until give_back runs
    for (int attempt = 0;; ++attempt) {
      if (conn == nullptr || PQstatus(conn.get()) != CONNECTION_OK) {
        conn.reset();
        absl::StatusOr<Conn> fresh = Connect(options_);
        if (!fresh.ok()) return fresh.status();
        if (absl::Status s = PrepareSession(fresh->get(), options_); !s.ok()) return s;
        conn = std::move(fresh).value();
      }
      auto result = fn(conn.get());
      if (result.ok() || !retry_read || attempt > 0 || PQstatus(conn.get()) == CONNECTION_OK) {
        return result;
      }
    }
  }

  const PostgresJobStoreOptions options_;
  StoreClock clock_;
  // Fixed size; slot i is touched only by the thread that holds i (not in free_).
  std::vector<Conn> slots_;
  absl::Mutex mu_;
  std::vector<int> free_ ABSL_GUARDED_BY(mu_);
};

bool ValidSchemaName(const std::string& s) {
  if (s.empty() || s.size() > 63 || (s[0] >= '0' && s[0] <= '9')) return false;
  for (char ch : s) {
    if (!((ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_')) return false;
  }
  return true;
}

}  // namespace

absl::Status PostgresJobStoreOptions::Validate() const {
  if (conninfo.empty()) {
    return absl::InvalidArgumentError(
        "PostgresJobStoreOptions.conninfo is empty; give a postgresql:// URI or "
        "\"host=... dbname=...\"");
  }
  char* error = nullptr;
  PQconninfoOption* parsed = PQconninfoParse(conninfo.c_str(), &error);
  if (parsed == nullptr) {
    const std::string reason = Trimmed(error);
    PQfreemem(error);
    return absl::InvalidArgumentError(
        absl::StrCat("job store connection string does not parse: ", reason));
  }
  PQconninfoFree(parsed);
  if (!ValidSchemaName(schema)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "job store schema \"", schema,
        "\" must be 1-63 lowercase letters, digits or '_', not starting with a digit"));
  }
  if (pool_size < 1 || pool_size > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat("job store pool_size ", pool_size, " is outside [1, 64]"));
  }
  if (connect_timeout_s < 1 || statement_timeout_ms < 1) {
    return absl::InvalidArgumentError(
        "job store connect_timeout_s and statement_timeout_ms must be >= 1");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<JobStore>> OpenPostgresJobStore(
    const PostgresJobStoreOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  std::vector<Conn> connections;
  for (int i = 0; i < options.pool_size; ++i) {
    ASSIGN_OR_RETURN(Conn c, Connect(options));
    if (i == 0) RETURN_IF_ERROR(EnsureSchema(c.get(), options.schema));
    RETURN_IF_ERROR(PrepareSession(c.get(), options));
    connections.push_back(std::move(c));
  }
  return std::unique_ptr<JobStore>(
      std::make_unique<PostgresJobStore>(options, std::move(connections)));
}

bool IsPostgresConninfo(const std::string& spec) {
  return absl::StartsWith(spec, "postgresql://") || absl::StartsWith(spec, "postgres://");
}

}  // namespace avatar

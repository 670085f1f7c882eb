#include "common/postgres/pg_pool.h"

#include <endian.h>

#include <cstring>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/util/status_macros.h"

namespace avatar::pg {
namespace {

std::string Trimmed(const char* message) {
  return std::string(absl::StripTrailingAsciiWhitespace(message == nullptr ? "" : message));
}

bool ValidSchemaName(const std::string& s) {
  if (s.empty() || s.size() > 63 || (s[0] >= '0' && s[0] <= '9')) return false;
  for (char ch : s) {
    if (!((ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_')) return false;
  }
  return true;
}

// Any fixed 64-bit key: serialises schema creation among every process using the database.
constexpr int64_t kSchemaLockKey = 0x61766174'6a6f6273;  // "avatjobs"

absl::Status EnsureSchema(PGconn* c, const PoolOptions& o, const SchemaSpec& spec) {
  const std::string& schema = o.schema;
  return InTransaction(c, [&]() -> absl::Status {
    RETURN_IF_ERROR(ExecSimple(c, absl::StrCat("SELECT pg_advisory_xact_lock(", kSchemaLockKey,
                                               ")"),
                               "locking the schema"));
    RETURN_IF_ERROR(ExecSimple(c, absl::StrCat("CREATE SCHEMA IF NOT EXISTS ", schema),
                               absl::StrCat("creating schema ", schema)));
    const std::string table = absl::StrCat(schema, ".", spec.version_table);
    RETURN_IF_ERROR(ExecSimple(
        c, absl::StrCat("CREATE TABLE IF NOT EXISTS ", table, " (version INTEGER NOT NULL)"),
        absl::StrCat("creating ", table)));
    Result r(PQexec(c, absl::StrCat("SELECT MAX(version) FROM ", table).c_str()));
    if (!Ok(r)) return PgStatus(c, r, "reading the schema version");
    if (PQgetisnull(r.get(), 0, 0)) {
      RETURN_IF_ERROR(ExecSimple(c, spec.ddl_v1(schema),
                                 absl::StrCat("creating the ", o.what, " tables in ", schema)));
      return ExecSimple(c, absl::StrCat("INSERT INTO ", table, " (version) VALUES (1)"),
                        "recording the schema version");
    }
    const int64_t version = std::stoll(PQgetvalue(r.get(), 0, 0));
    if (version > spec.supported_version) {
      return absl::FailedPreconditionError(absl::StrCat(
          o.what, " schema ", schema, " on ", Describe(c), " has schema version ", version,
          ", newer than the ", spec.supported_version,
          " this binary supports; run a newer binary"));
    }
    // Migrations from older versions go here when version 2 exists.
    return absl::OkStatus();
  });
}

}  // namespace

absl::Status PoolOptions::Validate() const {
  if (conninfo.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        what, " connection string is empty; give a postgresql:// URI or \"host=... dbname=...\""));
  }
  char* error = nullptr;
  PQconninfoOption* parsed = PQconninfoParse(conninfo.c_str(), &error);
  if (parsed == nullptr) {
    const std::string reason = Trimmed(error);
    PQfreemem(error);
    return absl::InvalidArgumentError(
        absl::StrCat(what, " connection string does not parse: ", reason));
  }
  PQconninfoFree(parsed);
  if (!ValidSchemaName(schema)) {
    return absl::InvalidArgumentError(absl::StrCat(
        what, " schema \"", schema,
        "\" must be 1-63 lowercase letters, digits or '_', not starting with a digit"));
  }
  if (pool_size < 1 || pool_size > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " pool_size ", pool_size, " is outside [1, 64]"));
  }
  if (connect_timeout_s < 1 || statement_timeout_ms < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " connect_timeout_s and statement_timeout_ms must be >= 1"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Pool>> Pool::Open(const PoolOptions& options,
                                                 const SchemaSpec& spec,
                                                 std::vector<Statement> statements) {
  RETURN_IF_ERROR(options.Validate());
  std::unique_ptr<Pool> pool(new Pool(options, std::move(statements)));
  for (int i = 0; i < options.pool_size; ++i) {
    ASSIGN_OR_RETURN(Conn c, pool->Connect());
    if (i == 0) RETURN_IF_ERROR(EnsureSchema(c.get(), options, spec));
    RETURN_IF_ERROR(pool->PrepareSession(c.get()));
    pool->slots_.push_back(std::move(c));
  }
  absl::MutexLock lock(&pool->mu_);
  for (int i = 0; i < options.pool_size; ++i) pool->free_.push_back(i);
  return pool;
}

absl::StatusOr<Conn> Pool::Connect() const {
  const std::string timeout = absl::StrCat(options_.connect_timeout_s);
  // Keywords after the expanded dbname override what the conninfo says.
  const char* keys[] = {"dbname", "connect_timeout", "application_name", nullptr};
  const char* values[] = {options_.conninfo.c_str(), timeout.c_str(), "avatard", nullptr};
  Conn c(PQconnectdbParams(keys, values, /*expand_dbname=*/1));
  if (c == nullptr) return absl::ResourceExhaustedError("libpq could not allocate a connection");
  if (PQstatus(c.get()) != CONNECTION_OK) {
    return absl::UnavailableError(absl::StrCat("cannot connect to the ", options_.what, ", ",
                                               Describe(c.get()), ": ",
                                               Trimmed(PQerrorMessage(c.get()))));
  }
  // CREATE ... IF NOT EXISTS raises NOTICEs; libpq would print them on stderr.
  PQsetNoticeProcessor(c.get(), [](void*, const char*) {}, nullptr);
  return c;
}

absl::Status Pool::PrepareSession(PGconn* c) const {
  RETURN_IF_ERROR(ExecSimple(c,
                             absl::StrCat("SET statement_timeout = ", options_.statement_timeout_ms,
                                          "; SET search_path TO ", options_.schema),
                             "configuring the session"));
  for (const Statement& s : statements_) {
    Result r(PQprepare(c, s.name, s.sql.c_str(), static_cast<int>(s.types.size()),
                       s.types.data()));
    if (!Ok(r)) return PgStatus(c, r, absl::StrCat("preparing ", s.name));
  }
  return absl::OkStatus();
}

Pool::Lease::Lease(Pool* pool) : pool_(pool) {
  absl::MutexLock lock(&pool_->mu_);
  pool_->mu_.Await(absl::Condition(
      +[](std::vector<int>* free) { return !free->empty(); }, &pool_->free_));
  slot_ = pool_->free_.back();
  pool_->free_.pop_back();
}

Pool::Lease::~Lease() {
  absl::MutexLock lock(&pool_->mu_);
  pool_->free_.push_back(slot_);
}

absl::Status Pool::Lease::EnsureOpen() {
  Conn& conn = pool_->slots_[slot_];
  if (conn != nullptr && PQstatus(conn.get()) == CONNECTION_OK) return absl::OkStatus();
  conn.reset();
  ASSIGN_OR_RETURN(Conn fresh, pool_->Connect());
  RETURN_IF_ERROR(pool_->PrepareSession(fresh.get()));
  conn = std::move(fresh);
  return absl::OkStatus();
}

Param I(int64_t v) { return {absl::StrCat(v)}; }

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

absl::Status InTransaction(PGconn* c, const std::function<absl::Status()>& body) {
  RETURN_IF_ERROR(ExecSimple(c, "BEGIN", "starting a transaction"));
  absl::Status s = body();
  if (!s.ok()) {
    if (PQstatus(c) == CONNECTION_OK) ExecSimple(c, "ROLLBACK", "rolling back").IgnoreError();
    return s;
  }
  return ExecSimple(c, "COMMIT", "committing");
}

bool Ok(const Result& r) {
  const ExecStatusType s = r ? PQresultStatus(r.get()) : PGRES_FATAL_ERROR;
  return s == PGRES_COMMAND_OK || s == PGRES_TUPLES_OK;
}

std::string SqlState(const Result& r) {
  const char* s = r ? PQresultErrorField(r.get(), PG_DIAG_SQLSTATE) : nullptr;
  return s ? s : "";
}

absl::Status PgStatus(PGconn* c, const Result& r, absl::string_view what) {
  std::string message = Trimmed(r ? PQresultErrorMessage(r.get()) : nullptr);
  if (message.empty()) message = Trimmed(PQerrorMessage(c));
  const std::string text = absl::StrCat(what, ": ", message);
  const std::string state = SqlState(r);
  if (PQstatus(c) != CONNECTION_OK || absl::StartsWith(state, "08") ||
      absl::StartsWith(state, "53") || absl::StartsWith(state, "57P")) {
    return absl::UnavailableError(absl::StrCat(text, " (", Describe(c), "; retry)"));
  }
  if (state == "57014") return absl::DeadlineExceededError(text);
  if (state == "40001" || state == "40P01") return absl::AbortedError(text);
  return absl::InternalError(text);
}

std::string Describe(PGconn* c) {
  const char* host = PQhost(c);
  const char* port = PQport(c);
  const char* db = PQdb(c);
  const char* user = PQuser(c);
  return absl::StrCat("PostgreSQL at ", host ? host : "?", ":", port ? port : "?",
                      " (database \"", db ? db : "?", "\", user \"", user ? user : "?", "\")");
}

std::string Bytes(const PGresult* r, int row, int col) {
  return std::string(PQgetvalue(r, row, col), PQgetlength(r, row, col));
}

int64_t Int64(const PGresult* r, int row, int col) {
  uint64_t big_endian = 0;
  std::memcpy(&big_endian, PQgetvalue(r, row, col), sizeof(big_endian));
  return static_cast<int64_t>(be64toh(big_endian));
}

}  // namespace avatar::pg

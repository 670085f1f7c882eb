// libpq plumbing shared by the PostgreSQL backends (the job store, the object catalog): a
// fixed pool of connections with the backend's statements prepared on each, re-opened when
// they break; versioned schema creation; parameters sent as text (bytea as binary) and
// results read in binary format; failures mapped to absl::Status codes.
#ifndef AVATAR_COMMON_POSTGRES_PG_POOL_H_
#define AVATAR_COMMON_POSTGRES_PG_POOL_H_

#include <libpq-fe.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"

namespace avatar::pg {

struct ResultDeleter {
  void operator()(PGresult* r) const { PQclear(r); }
};
using Result = std::unique_ptr<PGresult, ResultDeleter>;
struct ConnDeleter {
  void operator()(PGconn* c) const { PQfinish(c); }
};
using Conn = std::unique_ptr<PGconn, ConnDeleter>;

// Parameter type OIDs (pg_type.h is a server header; these values are fixed).
inline constexpr Oid kText = 25;
inline constexpr Oid kBytea = 17;
inline constexpr Oid kInt8 = 20;

struct PoolOptions {
  // libpq connection string or URI ("postgresql://user@host:5432/db", "host=... dbname=...").
  // Unset parts fall back to libpq's environment (PGHOST, PGPASSWORD, ...) and ~/.pgpass.
  std::string conninfo;
  // Schema holding the backend's tables, created if missing: lowercase letters, digits and
  // '_', not starting with a digit, at most 63 bytes.
  std::string schema;
  int pool_size = 4;  // connections kept open; calls beyond this many at once wait
  // Bounds on a connection attempt and on any one statement (UNAVAILABLE /
  // DEADLINE_EXCEEDED instead of hanging the caller).
  int connect_timeout_s = 10;
  int statement_timeout_ms = 30000;
  // What the options are for, in messages ("job store", "object catalog").
  std::string what = "database";

  absl::Status Validate() const;
};

// A named statement prepared on every connection.
struct Statement {
  const char* name;
  std::string sql;
  std::vector<Oid> types;
};

// A versioned schema: `ddl_v1(schema)` creates the tables (names qualified by the schema)
// the first time; `version_table` (in the schema) records the version.
struct SchemaSpec {
  std::string version_table;
  int supported_version = 1;
  std::function<std::string(const std::string& schema)> ddl_v1;
};

class Pool {
 public:
  // Connects, creates or checks the schema once (under an advisory lock, so processes that
  // start together do not race), prepares the statements on every connection. UNAVAILABLE
  // if the server cannot be reached (naming host, port, database and user, never the
  // password), FAILED_PRECONDITION if the schema is newer than spec.supported_version.
  static absl::StatusOr<std::unique_ptr<Pool>> Open(const PoolOptions& options,
                                                    const SchemaSpec& spec,
                                                    std::vector<Statement> statements);

  // Runs fn(PGconn*) on a leased connection, re-opening it first if it broke on an earlier
  // call. With retry_read, a call that fails because its connection broke runs once more on
  // a fresh one: after a database restart every pooled connection is stale and the first
  // use is what finds out. Writes must not set it (a write may have committed before the
  // reply was lost); they fail with UNAVAILABLE.
  template <typename Fn>
  auto With(Fn&& fn, bool retry_read = false) -> decltype(fn(static_cast<PGconn*>(nullptr))) {
    Lease lease(this);
    for (int attempt = 0;; ++attempt) {
      if (absl::Status s = lease.EnsureOpen(); !s.ok()) return s;
      auto result = fn(lease.conn());
      if (result.ok() || !retry_read || attempt > 0 || PQstatus(lease.conn()) == CONNECTION_OK) {
        return result;
      }
    }
  }

  const PoolOptions& options() const { return options_; }

 private:
  class Lease {
   public:
    explicit Lease(Pool* pool);
    ~Lease();
    absl::Status EnsureOpen();
    PGconn* conn() { return pool_->slots_[slot_].get(); }

   private:
    Pool* pool_;
    int slot_;
  };

  Pool(PoolOptions options, std::vector<Statement> statements)
      : options_(std::move(options)), statements_(std::move(statements)) {}
  absl::StatusOr<Conn> Connect() const;
  absl::Status PrepareSession(PGconn* c) const;

  const PoolOptions options_;
  const std::vector<Statement> statements_;
  // Fixed size once open; slot i is touched only by the thread leasing it.
  std::vector<Conn> slots_;
  absl::Mutex mu_;
  std::vector<int> free_ ABSL_GUARDED_BY(mu_);
};

// A parameter: text format, or bytea in binary.
struct Param {
  std::string value;
  bool binary = false;
};
inline Param T(absl::string_view s) { return {std::string(s)}; }
Param I(int64_t v);
inline Param B(absl::string_view s) { return {std::string(s), true}; }

// Runs a prepared statement; results in binary format.
Result Exec(PGconn* c, const char* statement, const std::vector<Param>& params);
// Runs SQL text (one or more statements); OK or the mapped error.
absl::Status ExecSimple(PGconn* c, const std::string& sql, absl::string_view what);

// BEGIN, body, COMMIT; ROLLBACK (best effort) when body fails.
absl::Status InTransaction(PGconn* c, const std::function<absl::Status()>& body);

bool Ok(const Result& r);
std::string SqlState(const Result& r);
// A failed statement as a status: lost connections and server shutdown or overload are
// UNAVAILABLE (retryable), statement_timeout is DEADLINE_EXCEEDED, serialization failures
// ABORTED, anything else INTERNAL. `what` says what was being done.
absl::Status PgStatus(PGconn* c, const Result& r, absl::string_view what);
// Where a connection points, for messages (never the password).
std::string Describe(PGconn* c);

// Binary-format result cells.
std::string Bytes(const PGresult* r, int row, int col);
int64_t Int64(const PGresult* r, int row, int col);

}  // namespace avatar::pg

#endif  // AVATAR_COMMON_POSTGRES_PG_POOL_H_

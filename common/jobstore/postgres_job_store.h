// Shared JobStore on PostgreSQL (libpq): what the coordinator uses past one machine, where
// several coordinators (or a restarted one on another host) must see the same records.
// Same semantics as the SQLite store and the same conformance suite; updates are the same
// compare-and-set on version ("UPDATE ... WHERE version = $n"), which PostgreSQL's row locks
// make safe under its default READ COMMITTED isolation.
#ifndef AVATAR_COMMON_JOBSTORE_POSTGRES_JOB_STORE_H_
#define AVATAR_COMMON_JOBSTORE_POSTGRES_JOB_STORE_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/jobstore/job_store.h"

namespace avatar {

// Version of the schema this binary writes; a database with a newer one is refused.
inline constexpr int kPostgresJobStoreSchemaVersion = 1;

struct PostgresJobStoreOptions {
  // libpq connection string or URI, e.g. "postgresql://avatar:secret@db:5432/avatar" or
  // "host=db port=5432 user=avatar dbname=avatar". Required. Unset parts fall back to
  // libpq's environment (PGHOST, PGPASSWORD, ...) and ~/.pgpass, so a password need not be
  // on the command line.
  std::string conninfo;
  // PostgreSQL schema holding the tables, created if missing: several deployments (or
  // tests) can share one database. Lowercase letters, digits and '_', not starting with a
  // digit, at most 63 bytes.
  std::string schema = "avatar";
  // Connections kept open; calls beyond this many at once wait for a free one.
  int pool_size = 4;
  // Bounds on a connection attempt and on any one statement; a call that hits either fails
  // with UNAVAILABLE / DEADLINE_EXCEEDED instead of hanging the coordinator.
  int connect_timeout_s = 10;
  int statement_timeout_ms = 30000;

  absl::Status Validate() const;
};

// Connects (pool_size connections), creating the schema and its tables if needed.
// UNAVAILABLE if the server cannot be reached (the message names the host and libpq's
// reason), FAILED_PRECONDITION if the schema has a newer version than
// kPostgresJobStoreSchemaVersion. A connection that breaks later is re-opened on its next
// use; the call that saw it break fails with UNAVAILABLE (its write may or may not have
// committed, as with any lost reply), so callers retry as they do for other UNAVAILABLEs.
absl::StatusOr<std::unique_ptr<JobStore>> OpenPostgresJobStore(
    const PostgresJobStoreOptions& options);

// True for a --job_store value naming PostgreSQL ("postgresql://..." or "postgres://...").
bool IsPostgresConninfo(const std::string& spec);

}  // namespace avatar

#endif  // AVATAR_COMMON_JOBSTORE_POSTGRES_JOB_STORE_H_

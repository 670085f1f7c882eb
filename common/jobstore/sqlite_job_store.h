// Embedded JobStore on SQLite in WAL mode: one file, safe to open from several store objects
// or processes at once (writes serialize on SQLite's lock, readers never block).
#ifndef AVATAR_COMMON_JOBSTORE_SQLITE_JOB_STORE_H_
#define AVATAR_COMMON_JOBSTORE_SQLITE_JOB_STORE_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/jobstore/job_store.h"

namespace avatar {

// Version of the schema this binary writes; a database with a newer one is refused.
inline constexpr int kSqliteJobStoreSchemaVersion = 1;

struct SqliteJobStoreOptions {
  // Database file, created if missing (its directory must exist). Required. ":memory:" is
  // refused: WAL needs a file; use NewMemoryJobStore() for an in-memory store.
  std::string path;
  // How long a statement waits for another connection's write lock before failing with
  // UNAVAILABLE. Default 5000 ms: far above any single write here (< 1 ms).
  int busy_timeout_ms = 5000;

  absl::Status Validate() const;
};

// Opens (creating or migrating the schema as needed). FAILED_PRECONDITION if the database
// has a newer schema version than kSqliteJobStoreSchemaVersion, or WAL cannot be enabled.
absl::StatusOr<std::unique_ptr<JobStore>> OpenSqliteJobStore(
    const SqliteJobStoreOptions& options);

}  // namespace avatar

#endif  // AVATAR_COMMON_JOBSTORE_SQLITE_JOB_STORE_H_

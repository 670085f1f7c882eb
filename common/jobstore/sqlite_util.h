// Thin RAII wrappers over the SQLite C API for sqlite_job_store.cc: prepared statements
// that reset themselves, and SQLite result codes mapped to absl::Status.
#ifndef AVATAR_COMMON_JOBSTORE_SQLITE_UTIL_H_
#define AVATAR_COMMON_JOBSTORE_SQLITE_UTIL_H_

#include <sqlite3.h>

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace avatar {
namespace sqlite_internal {

// Status for result code `rc` on `db`: BUSY/LOCKED -> UNAVAILABLE (retry), FULL ->
// RESOURCE_EXHAUSTED, CORRUPT/NOTADB -> DATA_LOSS, CANTOPEN/READONLY -> FAILED_PRECONDITION,
// else INTERNAL; the message has `context` and SQLite's own explanation.
absl::Status SqliteStatus(sqlite3* db, int rc, absl::string_view context);

// Runs one or more SQL statements without results.
absl::Status Exec(sqlite3* db, const char* sql);

// A prepared statement. Bind*, then Step() until it returns false (done) or an error.
// Binding uses SQLITE_STATIC: bound strings must outlive the step loop (they always do
// here: they are the caller's arguments). Reset() clears bindings for reuse.
class Statement {
 public:
  Statement() = default;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  ~Statement();

  absl::Status Prepare(sqlite3* db, const char* sql);
  void BindText(int index, absl::string_view value);
  void BindBlob(int index, absl::string_view value);
  void BindInt64(int index, int64_t value);
  // true: a row is available; false: done.
  absl::StatusOr<bool> Step();
  void Reset();

  std::string ColumnText(int index) const;
  std::string ColumnBlob(int index) const;
  int64_t ColumnInt64(int index) const;
  // Result code of the last failed Step(), e.g. to tell SQLITE_CONSTRAINT_UNIQUE apart.
  int last_rc() const { return last_rc_; }

 private:
  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
  const char* sql_ = "";
  int last_rc_ = SQLITE_OK;
};

// Resets `statement` when the scope ends, so no statement is left mid-step holding a read
// transaction open (which would block WAL checkpoints).
class ScopedReset {
 public:
  explicit ScopedReset(Statement* statement) : statement_(statement) {}
  ~ScopedReset() { statement_->Reset(); }
  ScopedReset(const ScopedReset&) = delete;
  ScopedReset& operator=(const ScopedReset&) = delete;

 private:
  Statement* statement_;
};

}  // namespace sqlite_internal
}  // namespace avatar

#endif  // AVATAR_COMMON_JOBSTORE_SQLITE_UTIL_H_

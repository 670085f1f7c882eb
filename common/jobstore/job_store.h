// JobStore: durable records for the coordinator (jobs, videos, uploads, avatars). Each
// record is an opaque serialized proto plus a few indexed columns; updates are optimistic
// (compare-and-set on version) so concurrent coordinators never lose a write.
// Embedded backend: SQLite in WAL mode (sqlite_job_store.h); shared: PostgreSQL
// (postgres_job_store.h); both pass the same conformance suite.
#ifndef AVATAR_COMMON_JOBSTORE_JOB_STORE_H_
#define AVATAR_COMMON_JOBSTORE_JOB_STORE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace avatar {

struct Record {
  std::string kind;     // table-like namespace: "job", "video", "upload", "avatar"
  std::string id;       // unique within kind
  std::string tenant;   // owner; every query is scoped by it
  std::string alt_key;  // optional secondary key unique per (kind, tenant) when non-empty
                        // (idempotency key for jobs)
  std::string state;    // indexed free-form state ("RUNNING", "SUCCEEDED", ...)
  std::string data;     // serialized payload (a proto)
  int64_t version = 0;  // set by the store: 1 on create, +1 on every update
  int64_t create_time_us = 0;  // set by the store
  int64_t update_time_us = 0;  // set by the store
};

struct RecordPage {
  std::vector<Record> records;  // newest first (create_time_us desc, id desc)
  std::string next_page_token;  // empty when done
};

class JobStore {
 public:
  virtual ~JobStore() = default;

  // ALREADY_EXISTS if (kind, id) exists, or if alt_key is non-empty and (kind, tenant,
  // alt_key) exists. Returns the stored record (version 1, times set).
  virtual absl::StatusOr<Record> Create(const Record& record) = 0;
  // NOT_FOUND if missing. `tenant` empty means "any tenant" (internal use only).
  virtual absl::StatusOr<Record> Get(absl::string_view kind, absl::string_view id,
                                     absl::string_view tenant) = 0;
  // NOT_FOUND if (kind, tenant, alt_key) has no record.
  virtual absl::StatusOr<Record> GetByAltKey(absl::string_view kind, absl::string_view tenant,
                                             absl::string_view alt_key) = 0;
  // Replaces state and data if the stored version equals record.version; ABORTED
  // otherwise (re-read and retry). Returns the new record.
  virtual absl::StatusOr<Record> Update(const Record& record) = 0;
  // NOT_FOUND if missing.
  virtual absl::Status Delete(absl::string_view kind, absl::string_view id,
                              absl::string_view tenant) = 0;
  // Records of one tenant, newest first, paged. page_size in [1, 1000]. As in Get, an empty
  // `tenant` means any tenant (internal use only). A page token is opaque and only valid for
  // the same kind and tenant (INVALID_ARGUMENT otherwise).
  virtual absl::StatusOr<RecordPage> List(absl::string_view kind, absl::string_view tenant,
                                          int page_size, absl::string_view page_token) = 0;
  // All records of `kind` whose state is one of `states`, any tenant (for resume on start),
  // newest first.
  virtual absl::StatusOr<std::vector<Record>> ListByState(
      absl::string_view kind, const std::vector<std::string>& states) = 0;
};

}  // namespace avatar

#endif  // AVATAR_COMMON_JOBSTORE_JOB_STORE_H_

// Helpers every JobStore backend shares so they behave identically: record validation,
// the opaque List page token, page_size checks and the store clock.
#ifndef AVATAR_COMMON_JOBSTORE_JOB_STORE_UTIL_H_
#define AVATAR_COMMON_JOBSTORE_JOB_STORE_UTIL_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "common/jobstore/job_store.h"

namespace avatar {

// Limits on the indexed columns (bytes). data may be up to kMaxRecordDataBytes.
inline constexpr size_t kMaxRecordKindBytes = 64;
inline constexpr size_t kMaxRecordFieldBytes = 256;  // id, tenant, alt_key, state
inline constexpr size_t kMaxRecordDataBytes = 64 << 20;
inline constexpr int kMaxListPageSize = 1000;

// Create(): kind and id non-empty; kind, id, tenant, alt_key and state within limits and
// free of control characters; data within kMaxRecordDataBytes. INVALID_ARGUMENT otherwise.
absl::Status ValidateRecordForCreate(const Record& record);
// Update(): kind and id non-empty, version >= 1, state/data within limits.
absl::Status ValidateRecordForUpdate(const Record& record);
// INVALID_ARGUMENT unless page_size is in [1, kMaxListPageSize].
absl::Status ValidateListPageSize(int page_size);

// The position after the last record of a List page: records sort by (create_time_us desc,
// id desc), so the next page holds those strictly "older" than this.
struct ListCursor {
  int64_t create_time_us = 0;
  std::string id;
};
// Opaque (web-safe base64) token naming the cursor and the (kind, tenant) it belongs to.
std::string EncodePageToken(absl::string_view kind, absl::string_view tenant,
                            const ListCursor& cursor);
// INVALID_ARGUMENT if the token is malformed or was issued for another kind/tenant.
absl::StatusOr<ListCursor> DecodePageToken(absl::string_view token, absl::string_view kind,
                                           absl::string_view tenant);
// List's first step in every backend: checks page_size and decodes page_token. An empty token
// gives the first page's cursor (INT64_MAX, ""), before every record the clock can write.
absl::StatusOr<ListCursor> StartList(absl::string_view kind, absl::string_view tenant,
                                     int page_size, absl::string_view page_token);
// List's last step: `records` (in List order, up to page_size + 1 of them, the extra one
// telling that another page exists) become the page and its next_page_token.
RecordPage FinishList(absl::string_view kind, absl::string_view tenant, int page_size,
                      std::vector<Record> records);
// True if `record` comes strictly after `cursor` in List order.
bool IsAfterCursor(const Record& record, const ListCursor& cursor);
// List order: newest first (create_time_us desc, then id desc).
bool NewerFirst(const Record& a, const Record& b);
// Sorts into List order and drops repeats of one (kind, id): what ListByState returns when a
// backend gathers its rows state by state (a state named twice must not repeat records).
void SortNewestFirstUnique(std::vector<Record>* records);

// What Create returns: the record as stored (version 1, both times now_us).
Record CreatedRecord(const Record& record, int64_t now_us);

// The errors every backend reports the same way: NOT_FOUND for (kind, id) and for an alt_key
// lookup, ALREADY_EXISTS for a taken id or alt_key.
absl::Status RecordNotFoundError(absl::string_view kind, absl::string_view id);
absl::Status AltKeyNotFoundError(absl::string_view kind, absl::string_view tenant,
                                 absl::string_view alt_key);
absl::Status RecordExistsError(const Record& record);
absl::Status AltKeyExistsError(const Record& record);

// ABORTED status for a failed compare-and-set, naming both versions.
absl::Status VersionConflictError(absl::string_view kind, absl::string_view id,
                                  int64_t stored_version, int64_t expected_version);

// Wall-clock microseconds that strictly increase across calls on one object, even if the
// system clock steps back or two calls land in the same microsecond: List order (create
// time) is then deterministic within a store.
class StoreClock {
 public:
  int64_t NextMicros();

 private:
  absl::Mutex mu_;
  int64_t last_us_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace avatar

#endif  // AVATAR_COMMON_JOBSTORE_JOB_STORE_UTIL_H_

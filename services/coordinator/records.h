// Typed lookups of coordinator records in the JobStore, with the NOT_FOUND message users
// see ("video 'vid_…' not found"), the same for a missing id and another tenant's id.
#ifndef AVATAR_SERVICES_COORDINATOR_RECORDS_H_
#define AVATAR_SERVICES_COORDINATOR_RECORDS_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "common/jobstore/job_store.h"

namespace avatar {

// `noun` names the kind for people: "job", "video", "upload", "avatar".
inline absl::StatusOr<Record> GetRecord(JobStore& store, const std::string& kind,
                                        const std::string& id, const std::string& tenant,
                                        const std::string& noun) {
  auto rec = store.Get(kind, id, tenant);
  if (!rec.ok() && rec.status().code() == absl::StatusCode::kNotFound) {
    return absl::NotFoundError(absl::StrCat(noun, " '", id, "' not found"));
  }
  return rec;
}

// GetRecord + parse of the proto payload (DATA_LOSS when it does not parse).
template <typename Proto>
absl::StatusOr<Proto> GetRecordData(JobStore& store, const std::string& kind,
                                    const std::string& id, const std::string& tenant,
                                    const std::string& noun, Record* record = nullptr) {
  auto rec = GetRecord(store, kind, id, tenant, noun);
  if (!rec.ok()) return rec.status();
  Proto data;
  if (!data.ParseFromString(rec->data)) {
    return absl::DataLossError(absl::StrCat(noun, " '", id, "' record is corrupt"));
  }
  if (record != nullptr) *record = *std::move(rec);
  return data;
}

}  // namespace avatar

#endif  // AVATAR_SERVICES_COORDINATOR_RECORDS_H_

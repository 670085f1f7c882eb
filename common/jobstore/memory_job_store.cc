// In-memory JobStore: records keyed by (kind, id), a secondary index for alt keys, one mutex.
#include "common/jobstore/memory_job_store.h"

#include <algorithm>
#include <map>
#include <optional>
#include <tuple>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/jobstore/job_store_util.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

using RecordKey = std::pair<std::string, std::string>;                 // kind, id
using AltKey = std::tuple<std::string, std::string, std::string>;      // kind, tenant, alt

class MemoryJobStore : public JobStore {
 public:
  absl::StatusOr<Record> Create(const Record& record) override {
    RETURN_IF_ERROR(ValidateRecordForCreate(record));
    absl::MutexLock lock(&mu_);
    RecordKey key{record.kind, record.id};
    if (records_.count(key) != 0) {
      return RecordExistsError(record);
    }
    AltKey alt{record.kind, record.tenant, record.alt_key};
    if (!record.alt_key.empty() && alt_index_.count(alt) != 0) {
      return absl::AlreadyExistsError(absl::StrCat(
          record.kind, " with alt_key \"", record.alt_key, "\" already exists for tenant \"",
          record.tenant, "\" (", alt_index_[alt], ")"));
    }
    const Record stored = CreatedRecord(record, clock_.NextMicros());
    if (!record.alt_key.empty()) alt_index_[alt] = record.id;
    records_[key] = stored;
    return stored;
  }

  absl::StatusOr<Record> Get(absl::string_view kind, absl::string_view id,
                             absl::string_view tenant) override {
    absl::MutexLock lock(&mu_);
    ASSIGN_OR_RETURN(const Record* record, Find(kind, id, tenant));
    return *record;
  }

  absl::StatusOr<Record> GetByAltKey(absl::string_view kind, absl::string_view tenant,
                                     absl::string_view alt_key) override {
    if (alt_key.empty()) return absl::InvalidArgumentError("GetByAltKey: alt_key is empty");
    absl::MutexLock lock(&mu_);
    auto it = alt_index_.find(AltKey{std::string(kind), std::string(tenant), std::string(alt_key)});
    if (it == alt_index_.end()) {
      return AltKeyNotFoundError(kind, tenant, alt_key);
    }
    return records_.at(RecordKey{std::string(kind), it->second});
  }

  absl::StatusOr<Record> Update(const Record& record) override {
    RETURN_IF_ERROR(ValidateRecordForUpdate(record));
    absl::MutexLock lock(&mu_);
    auto it = records_.find(RecordKey{record.kind, record.id});
    if (it == records_.end() || (!record.tenant.empty() && it->second.tenant != record.tenant)) {
      return NotFound(record.kind, record.id);
    }
    Record& stored = it->second;
    if (stored.version != record.version) {
      return VersionConflictError(record.kind, record.id, stored.version, record.version);
    }
    stored.state = record.state;
    stored.data = record.data;
    stored.version += 1;
    stored.update_time_us = clock_.NextMicros();
    return stored;
  }

  absl::Status Delete(absl::string_view kind, absl::string_view id,
                      absl::string_view tenant) override {
    absl::MutexLock lock(&mu_);
    ASSIGN_OR_RETURN(const Record* record, Find(kind, id, tenant));
    if (!record->alt_key.empty()) {
      alt_index_.erase(AltKey{record->kind, record->tenant, record->alt_key});
    }
    records_.erase(RecordKey{std::string(kind), std::string(id)});
    return absl::OkStatus();
  }

  absl::StatusOr<RecordPage> List(absl::string_view kind, absl::string_view tenant,
                                  int page_size, absl::string_view page_token) override {
    ASSIGN_OR_RETURN(const ListCursor cursor, StartList(kind, tenant, page_size, page_token));
    std::vector<Record> matching;
    {
      absl::MutexLock lock(&mu_);
      const std::string k(kind);
      for (auto it = records_.lower_bound(RecordKey{k, ""});
           it != records_.end() && it->first.first == k; ++it) {
        const Record& r = it->second;
        if ((tenant.empty() || r.tenant == tenant) && IsAfterCursor(r, cursor)) {
          matching.push_back(r);
        }
      }
    }
    std::sort(matching.begin(), matching.end(), NewerFirst);
    if (static_cast<int>(matching.size()) > page_size + 1) matching.resize(page_size + 1);
    return FinishList(kind, tenant, page_size, std::move(matching));
  }

  absl::StatusOr<std::vector<Record>> ListByState(
      absl::string_view kind, const std::vector<std::string>& states) override {
    std::vector<Record> out;
    {
      absl::MutexLock lock(&mu_);
      const std::string k(kind);
      for (auto it = records_.lower_bound(RecordKey{k, ""});
           it != records_.end() && it->first.first == k; ++it) {
        if (std::find(states.begin(), states.end(), it->second.state) != states.end()) {
          out.push_back(it->second);
        }
      }
    }
    std::sort(out.begin(), out.end(), NewerFirst);
    return out;
  }

 private:
  static absl::Status NotFound(absl::string_view kind, absl::string_view id) {
    return RecordNotFoundError(kind, id);
  }

  // Tenant-scoped lookup: a record of another tenant is reported as missing, not forbidden,
  // so ids of other tenants cannot be probed.
  absl::StatusOr<const Record*> Find(absl::string_view kind, absl::string_view id,
                                     absl::string_view tenant)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    auto it = records_.find(RecordKey{std::string(kind), std::string(id)});
    if (it == records_.end() || (!tenant.empty() && it->second.tenant != tenant)) {
      return NotFound(kind, id);
    }
    return &it->second;
  }

  absl::Mutex mu_;
  std::map<RecordKey, Record> records_ ABSL_GUARDED_BY(mu_);
  std::map<AltKey, std::string> alt_index_ ABSL_GUARDED_BY(mu_);  // -> id
  StoreClock clock_;
};

}  // namespace

std::unique_ptr<JobStore> NewMemoryJobStore() { return std::make_unique<MemoryJobStore>(); }

}  // namespace avatar

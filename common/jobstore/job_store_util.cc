// Record validation, page tokens and the strictly increasing store clock.
#include "common/jobstore/job_store_util.h"

#include <algorithm>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

constexpr absl::string_view kTokenVersion = "1";

absl::Status CheckField(absl::string_view name, absl::string_view value, size_t max_bytes,
                        bool required) {
  if (required && value.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("record ", name, " is empty"));
  }
  if (value.size() > max_bytes) {
    return absl::InvalidArgumentError(absl::StrCat("record ", name, " is ", value.size(),
                                                   " bytes; the maximum is ", max_bytes));
  }
  for (size_t i = 0; i < value.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(value[i]);
    if (c < 0x20 || c == 0x7f) {
      return absl::InvalidArgumentError(absl::StrCat(
          "record ", name, " contains control character 0x", absl::Hex(c), " at offset ", i));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckData(const Record& record) {
  if (record.data.size() > kMaxRecordDataBytes) {
    return absl::InvalidArgumentError(absl::StrCat("record data is ", record.data.size(),
                                                   " bytes; the maximum is ",
                                                   kMaxRecordDataBytes));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateRecordForCreate(const Record& record) {
  RETURN_IF_ERROR(CheckField("kind", record.kind, kMaxRecordKindBytes, true));
  RETURN_IF_ERROR(CheckField("id", record.id, kMaxRecordFieldBytes, true));
  RETURN_IF_ERROR(CheckField("tenant", record.tenant, kMaxRecordFieldBytes, false));
  RETURN_IF_ERROR(CheckField("alt_key", record.alt_key, kMaxRecordFieldBytes, false));
  RETURN_IF_ERROR(CheckField("state", record.state, kMaxRecordFieldBytes, false));
  return CheckData(record);
}

absl::Status ValidateRecordForUpdate(const Record& record) {
  RETURN_IF_ERROR(CheckField("kind", record.kind, kMaxRecordKindBytes, true));
  RETURN_IF_ERROR(CheckField("id", record.id, kMaxRecordFieldBytes, true));
  RETURN_IF_ERROR(CheckField("state", record.state, kMaxRecordFieldBytes, false));
  if (record.version < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "record version ", record.version,
        " is not a stored version (>= 1); pass the version from Get/Create"));
  }
  return CheckData(record);
}

absl::Status ValidateListPageSize(int page_size) {
  if (page_size < 1 || page_size > kMaxListPageSize) {
    return absl::InvalidArgumentError(absl::StrCat("page_size ", page_size,
                                                   " is outside [1, ", kMaxListPageSize, "]"));
  }
  return absl::OkStatus();
}

std::string EncodePageToken(absl::string_view kind, absl::string_view tenant,
                            const ListCursor& cursor) {
  // Fields cannot contain '\n' (control characters are rejected on Create).
  return absl::WebSafeBase64Escape(absl::StrJoin(
      {kTokenVersion, kind, tenant, absl::string_view(absl::StrCat(cursor.create_time_us)),
       absl::string_view(cursor.id)},
      "\n"));
}

absl::StatusOr<ListCursor> DecodePageToken(absl::string_view token, absl::string_view kind,
                                           absl::string_view tenant) {
  std::string raw;
  if (!absl::WebSafeBase64Unescape(token, &raw)) {
    return absl::InvalidArgumentError("page token is not one returned by List (bad encoding)");
  }
  std::vector<std::string> parts = absl::StrSplit(raw, '\n');
  ListCursor cursor;
  if (parts.size() != 5 || parts[0] != kTokenVersion ||
      !absl::SimpleAtoi(parts[3], &cursor.create_time_us) || parts[4].empty()) {
    return absl::InvalidArgumentError("page token is not one returned by List (bad contents)");
  }
  if (parts[1] != kind || parts[2] != tenant) {
    return absl::InvalidArgumentError(
        absl::StrCat("page token was issued for kind \"", parts[1], "\" tenant \"", parts[2],
                     "\", not kind \"", kind, "\" tenant \"", tenant, "\""));
  }
  cursor.id = std::move(parts[4]);
  return cursor;
}

absl::StatusOr<ListCursor> StartList(absl::string_view kind, absl::string_view tenant,
                                     int page_size, absl::string_view page_token) {
  RETURN_IF_ERROR(ValidateListPageSize(page_size));
  if (page_token.empty()) return ListCursor{INT64_MAX, ""};
  return DecodePageToken(page_token, kind, tenant);
}

RecordPage FinishList(absl::string_view kind, absl::string_view tenant, int page_size,
                      std::vector<Record> records) {
  RecordPage page;
  page.records = std::move(records);
  if (static_cast<int>(page.records.size()) > page_size) {
    page.records.resize(page_size);
    page.next_page_token = EncodePageToken(
        kind, tenant, {page.records.back().create_time_us, page.records.back().id});
  }
  return page;
}

bool IsAfterCursor(const Record& record, const ListCursor& cursor) {
  return record.create_time_us < cursor.create_time_us ||
         (record.create_time_us == cursor.create_time_us && record.id < cursor.id);
}

bool NewerFirst(const Record& a, const Record& b) {
  return a.create_time_us != b.create_time_us ? a.create_time_us > b.create_time_us
                                              : a.id > b.id;
}

void SortNewestFirstUnique(std::vector<Record>* records) {
  std::sort(records->begin(), records->end(), NewerFirst);
  records->erase(std::unique(records->begin(), records->end(),
                             [](const Record& a, const Record& b) {
                               return a.kind == b.kind && a.id == b.id;
                             }),
                 records->end());
}

Record CreatedRecord(const Record& record, int64_t now_us) {
  Record stored = record;
  stored.version = 1;
  stored.create_time_us = now_us;
  stored.update_time_us = now_us;
  return stored;
}

absl::Status RecordNotFoundError(absl::string_view kind, absl::string_view id) {
  return absl::NotFoundError(absl::StrCat(kind, " \"", id, "\" not found"));
}

absl::Status AltKeyNotFoundError(absl::string_view kind, absl::string_view tenant,
                                 absl::string_view alt_key) {
  return absl::NotFoundError(absl::StrCat(kind, " with alt_key \"", alt_key,
                                          "\" not found for tenant \"", tenant, "\""));
}

absl::Status RecordExistsError(const Record& record) {
  return absl::AlreadyExistsError(
      absl::StrCat(record.kind, " \"", record.id, "\" already exists"));
}

absl::Status AltKeyExistsError(const Record& record) {
  return absl::AlreadyExistsError(absl::StrCat(record.kind, " with alt_key \"",
                                               record.alt_key, "\" already exists for tenant \"",
                                               record.tenant, "\""));
}

absl::Status VersionConflictError(absl::string_view kind, absl::string_view id,
                                  int64_t stored_version, int64_t expected_version) {
  return absl::AbortedError(absl::StrCat(
      kind, " \"", id, "\" was updated concurrently: stored version is ", stored_version,
      ", the update was based on version ", expected_version, "; re-read and retry"));
}

int64_t StoreClock::NextMicros() {
  absl::MutexLock lock(&mu_);
  last_us_ = std::max(absl::ToUnixMicros(absl::Now()), last_us_ + 1);
  return last_us_;
}

}  // namespace avatar

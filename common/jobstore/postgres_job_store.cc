// PostgreSQL JobStore on the shared libpq pool (common/postgres): the SQLite store's table
// and statements, with the same compare-and-set on version.
#include "common/jobstore/postgres_job_store.h"

#include <cstring>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/jobstore/job_store_util.h"
#include "common/postgres/pg_pool.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

using pg::B;
using pg::I;
using pg::Param;
using pg::Result;
using pg::T;

#define RECORD_COLUMNS \
  "kind, id, tenant, alt_key, state, data, version, create_time_us, update_time_us"

Record ReadRecord(const PGresult* r, int row) {
  using pg::Bytes;
  using pg::Int64;
  Record out;
  out.kind = Bytes(r, row, 0);
  out.id = Bytes(r, row, 1);
  out.tenant = Bytes(r, row, 2);
  out.alt_key = Bytes(r, row, 3);
  out.state = Bytes(r, row, 4);
  out.data = Bytes(r, row, 5);
  out.version = Int64(r, row, 6);
  out.create_time_us = Int64(r, row, 7);
  out.update_time_us = Int64(r, row, 8);
  return out;
}

std::vector<Record> ReadRecords(const Result& r) {
  std::vector<Record> out;
  for (int row = 0; row < PQntuples(r.get()); ++row) out.push_back(ReadRecord(r.get(), row));
  return out;
}

// The same statements as the SQLite store; "C" collation (in the schema) makes id order
// bytewise, as List's page cursor assumes.
std::vector<pg::Statement> Statements() {
  using pg::kBytea;
  using pg::kInt8;
  using pg::kText;
  return {
      {"insert",
       "INSERT INTO records (" RECORD_COLUMNS ") VALUES ($1, $2, $3, $4, $5, $6, 1, $7, $7)",
       {kText, kText, kText, kText, kText, kBytea, kInt8}},
      {"get", "SELECT " RECORD_COLUMNS " FROM records WHERE kind = $1 AND id = $2",
       {kText, kText}},
      {"get_by_alt",
       "SELECT " RECORD_COLUMNS " FROM records"
       " WHERE kind = $1 AND tenant = $2 AND alt_key = $3 AND alt_key <> ''",
       {kText, kText, kText}},
      {"update",
       "UPDATE records SET state = $1, data = $2, version = version + 1, update_time_us = $3"
       " WHERE kind = $4 AND id = $5 AND version = $6 AND ($7 = '' OR tenant = $7)"
       " RETURNING " RECORD_COLUMNS,
       {kText, kBytea, kInt8, kText, kText, kInt8, kText}},
      {"delete", "DELETE FROM records WHERE kind = $1 AND id = $2 AND ($3 = '' OR tenant = $3)",
       {kText, kText, kText}},
      {"list_tenant",
       "SELECT " RECORD_COLUMNS " FROM records WHERE kind = $1 AND tenant = $2"
       " AND (create_time_us, id) < ($3, $4) ORDER BY create_time_us DESC, id DESC LIMIT $5",
       {kText, kText, kInt8, kText, kInt8}},
      {"list_any",
       "SELECT " RECORD_COLUMNS " FROM records WHERE kind = $1"
       " AND (create_time_us, id) < ($2, $3) ORDER BY create_time_us DESC, id DESC LIMIT $4",
       {kText, kInt8, kText, kInt8}},
      {"by_state", "SELECT " RECORD_COLUMNS " FROM records WHERE kind = $1 AND state = $2",
       {kText, kText}},
  };
}

// Version 1 schema, tables qualified by the schema name.
std::string SchemaV1(const std::string& s) {
  return absl::StrCat(
      "CREATE TABLE ", s, ".records (",
      " kind TEXT COLLATE \"C\" NOT NULL, id TEXT COLLATE \"C\" NOT NULL,"
      " tenant TEXT COLLATE \"C\" NOT NULL, alt_key TEXT COLLATE \"C\" NOT NULL DEFAULT '',"
      " state TEXT COLLATE \"C\" NOT NULL, data BYTEA NOT NULL, version BIGINT NOT NULL,"
      " create_time_us BIGINT NOT NULL, update_time_us BIGINT NOT NULL,"
      " CONSTRAINT records_pkey PRIMARY KEY (kind, id));"
      "CREATE UNIQUE INDEX records_alt_key ON ", s,
      ".records (kind, tenant, alt_key) WHERE alt_key <> '';"
      "CREATE INDEX records_by_tenant_time ON ", s,
      ".records (kind, tenant, create_time_us, id);"
      "CREATE INDEX records_by_time ON ", s, ".records (kind, create_time_us, id);"
      "CREATE INDEX records_by_state ON ", s, ".records (kind, state);");
}

class PostgresJobStore : public JobStore {
 public:
  explicit PostgresJobStore(std::unique_ptr<pg::Pool> pool) : pool_(std::move(pool)) {}

  absl::StatusOr<Record> Create(const Record& record) override {
    RETURN_IF_ERROR(ValidateRecordForCreate(record));
    return pool_->With([&](PGconn* c) -> absl::StatusOr<Record> {
      const int64_t now_us = clock_.NextMicros();
      Result r = pg::Exec(c, "insert",
                      {T(record.kind), T(record.id), T(record.tenant), T(record.alt_key),
                       T(record.state), B(record.data), I(now_us)});
      if (!pg::Ok(r)) {
        if (pg::SqlState(r) == "23505") {  // unique_violation: which constraint
          const char* constraint = PQresultErrorField(r.get(), PG_DIAG_CONSTRAINT_NAME);
          if (constraint != nullptr && std::strcmp(constraint, "records_alt_key") == 0) {
            return AltKeyExistsError(record);
          }
          return RecordExistsError(record);
        }
        return pg::PgStatus(c, r, absl::StrCat("job store: creating ", record.kind, " ", record.id));
      }
      return CreatedRecord(record, now_us);
    });
  }

  absl::StatusOr<Record> Get(absl::string_view kind, absl::string_view id,
                             absl::string_view tenant) override {
    return pool_->With([&](PGconn* c) -> absl::StatusOr<Record> {
      ASSIGN_OR_RETURN(std::vector<Record> rows, Query(c, "get", {T(kind), T(id)}));
      // Another tenant's record reads as missing so ids of other tenants cannot be probed.
      if (rows.empty() || (!tenant.empty() && rows[0].tenant != tenant)) {
        return RecordNotFoundError(kind, id);
      }
      return std::move(rows[0]);
    }, /*retry_read=*/true);
  }

  absl::StatusOr<Record> GetByAltKey(absl::string_view kind, absl::string_view tenant,
                                     absl::string_view alt_key) override {
    if (alt_key.empty()) return absl::InvalidArgumentError("GetByAltKey: alt_key is empty");
    return pool_->With([&](PGconn* c) -> absl::StatusOr<Record> {
      ASSIGN_OR_RETURN(std::vector<Record> rows,
                       Query(c, "get_by_alt", {T(kind), T(tenant), T(alt_key)}));
      if (rows.empty()) return AltKeyNotFoundError(kind, tenant, alt_key);
      return std::move(rows[0]);
    }, /*retry_read=*/true);
  }

  absl::StatusOr<Record> Update(const Record& record) override {
    RETURN_IF_ERROR(ValidateRecordForUpdate(record));
    return pool_->With([&](PGconn* c) -> absl::StatusOr<Record> {
      ASSIGN_OR_RETURN(std::vector<Record> rows,
                       Query(c, "update",
                             {T(record.state), B(record.data), I(clock_.NextMicros()),
                              T(record.kind), T(record.id), I(record.version),
                              T(record.tenant)}));
      if (!rows.empty()) return std::move(rows[0]);
      // Nothing matched: missing (or another tenant's), or a stale version.
      ASSIGN_OR_RETURN(std::vector<Record> current,
                       Query(c, "get", {T(record.kind), T(record.id)}));
      if (current.empty() || (!record.tenant.empty() && current[0].tenant != record.tenant)) {
        return RecordNotFoundError(record.kind, record.id);
      }
      return VersionConflictError(record.kind, record.id, current[0].version, record.version);
    });
  }

  absl::Status Delete(absl::string_view kind, absl::string_view id,
                      absl::string_view tenant) override {
    return pool_->With([&](PGconn* c) -> absl::Status {
      Result r = pg::Exec(c, "delete", {T(kind), T(id), T(tenant)});
      if (!pg::Ok(r)) return pg::PgStatus(c, r, absl::StrCat("job store: deleting ", kind, " ", id));
      if (std::strcmp(PQcmdTuples(r.get()), "0") == 0) return RecordNotFoundError(kind, id);
      return absl::OkStatus();
    });
  }

  absl::StatusOr<RecordPage> List(absl::string_view kind, absl::string_view tenant,
                                  int page_size, absl::string_view page_token) override {
    ASSIGN_OR_RETURN(const ListCursor cursor, StartList(kind, tenant, page_size, page_token));
    return pool_->With([&](PGconn* c) -> absl::StatusOr<RecordPage> {
      const int64_t limit = page_size + 1;  // one extra row tells whether another page exists
      std::vector<Record> records;
      if (tenant.empty()) {
        ASSIGN_OR_RETURN(records,
                         Query(c, "list_any",
                               {T(kind), I(cursor.create_time_us), T(cursor.id), I(limit)}));
      } else {
        ASSIGN_OR_RETURN(records, Query(c, "list_tenant",
                                        {T(kind), T(tenant), I(cursor.create_time_us),
                                         T(cursor.id), I(limit)}));
      }
      return FinishList(kind, tenant, page_size, std::move(records));
    }, /*retry_read=*/true);
  }

  absl::StatusOr<std::vector<Record>> ListByState(
      absl::string_view kind, const std::vector<std::string>& states) override {
    return pool_->With([&](PGconn* c) -> absl::StatusOr<std::vector<Record>> {
      std::vector<Record> out;
      for (const std::string& state : states) {
        ASSIGN_OR_RETURN(std::vector<Record> rows, Query(c, "by_state", {T(kind), T(state)}));
        for (Record& r : rows) out.push_back(std::move(r));
      }
      SortNewestFirstUnique(&out);
      return out;
    }, /*retry_read=*/true);
  }

 private:
  static absl::StatusOr<std::vector<Record>> Query(PGconn* c, const char* statement,
                                                   const std::vector<Param>& params) {
    Result r = pg::Exec(c, statement, params);
    if (!pg::Ok(r)) return pg::PgStatus(c, r, absl::StrCat("job store ", statement));
    return ReadRecords(r);
  }

  std::unique_ptr<pg::Pool> pool_;
  StoreClock clock_;
};

pg::PoolOptions PoolOptionsFor(const PostgresJobStoreOptions& o) {
  pg::PoolOptions p;
  p.conninfo = o.conninfo;
  p.schema = o.schema;
  p.pool_size = o.pool_size;
  p.connect_timeout_s = o.connect_timeout_s;
  p.statement_timeout_ms = o.statement_timeout_ms;
  p.what = "job store";
  return p;
}

}  // namespace

absl::Status PostgresJobStoreOptions::Validate() const {
  return PoolOptionsFor(*this).Validate();
}

absl::StatusOr<std::unique_ptr<JobStore>> OpenPostgresJobStore(
    const PostgresJobStoreOptions& options) {
  pg::SchemaSpec spec;
  spec.version_table = "schema_version";
  spec.supported_version = kPostgresJobStoreSchemaVersion;
  spec.ddl_v1 = SchemaV1;
  ASSIGN_OR_RETURN(std::unique_ptr<pg::Pool> pool,
                   pg::Pool::Open(PoolOptionsFor(options), spec, Statements()));
  return std::unique_ptr<JobStore>(std::make_unique<PostgresJobStore>(std::move(pool)));
}

bool IsPostgresConninfo(const std::string& spec) {
  return absl::StartsWith(spec, "postgresql://") || absl::StartsWith(spec, "postgres://");
}

}  // namespace avatar

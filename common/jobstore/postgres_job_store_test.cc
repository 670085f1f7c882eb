// The PostgreSQL JobStore against a real server this binary starts (postgres_test_server.h):
// the shared conformance suite, then what only a shared database has: several store
// objects (coordinators) on one schema, a database restart, schema versioning, an
// unreachable server and option validation.
#include "common/jobstore/postgres_job_store.h"

#include <libpq-fe.h>

#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/jobstore/job_store_conformance.h"
#include "common/postgres/postgres_test_server.h"
#include "common/testing/shared_test_server.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace avatar {
namespace {

using ::testing::HasSubstr;

PostgresTestServer* Server() {
  return SharedTestServer<PostgresTestServer>("the test PostgreSQL server",
                                              [] { return PostgresTestServer::Start(); });
}

std::string NewSchema() {
  static std::atomic<int> next{0};
  return absl::StrCat("t", next++);
}

PostgresJobStoreOptions OptionsFor(const std::string& schema) {
  PostgresJobStoreOptions o;
  o.conninfo = Server() ? Server()->conninfo() : "host=127.0.0.1 port=1";
  o.schema = schema;
  o.connect_timeout_s = 5;
  return o;
}

std::unique_ptr<JobStore> Open(const PostgresJobStoreOptions& o) {
  absl::StatusOr<std::unique_ptr<JobStore>> store = OpenPostgresJobStore(o);
  EXPECT_TRUE(store.ok()) << store.status();
  return store.ok() ? std::move(store).value() : nullptr;
}

const bool kRegistered = [] {
  RegisterJobStoreConformanceTests("PostgresJobStore",
                                   {[] { return Open(OptionsFor(NewSchema())); }});
  return true;
}();

Record NewJob(const std::string& id, const std::string& data = "0") {
  Record r;
  r.kind = "job";
  r.id = id;
  r.tenant = "alice";
  r.state = "QUEUED";
  r.data = data;
  return r;
}

// Runs one statement on a connection of its own; returns libpq's error text ("" if fine).
std::string RawExec(const std::string& sql) {
  PGconn* c = PQconnectdb(Server()->conninfo().c_str());
  PGresult* r = PQexec(c, sql.c_str());
  const ExecStatusType s = PQresultStatus(r);
  std::string error = (s == PGRES_COMMAND_OK || s == PGRES_TUPLES_OK) ? "" : PQerrorMessage(c);
  PQclear(r);
  PQfinish(c);
  return error;
}

TEST(PostgresJobStoreTest, StoresOnOneSchemaShareRecordsAndCompareAndSet) {
  ASSERT_NE(Server(), nullptr);
  const PostgresJobStoreOptions o = OptionsFor(NewSchema());
  std::unique_ptr<JobStore> a = Open(o), b = Open(o);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(a->Create(NewJob("job_1", std::string("\0\x01\xff", 3))).ok());
  absl::StatusOr<Record> seen = b->Get("job", "job_1", "alice");
  ASSERT_TRUE(seen.ok()) << seen.status();
  EXPECT_EQ(seen->data, std::string("\0\x01\xff", 3));  // bytea round trip, NUL included

  // Both coordinators update the same version: exactly one wins, the other is told to retry.
  Record from_a = *seen, from_b = *seen;
  from_a.state = "RUNNING";
  from_b.state = "CANCELLED";
  ASSERT_TRUE(a->Update(from_a).ok());
  absl::StatusOr<Record> lost = b->Update(from_b);
  EXPECT_EQ(lost.status().code(), absl::StatusCode::kAborted) << lost.status();

  // Read-modify-write from 4 threads over both stores: no increment is lost.
  constexpr int kThreads = 4, kIncrements = 25;
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      JobStore& store = t % 2 ? *a : *b;
      for (int i = 0; i < kIncrements; ++i) {
        while (true) {
          absl::StatusOr<Record> r = store.Get("job", "job_1", "alice");
          if (!r.ok()) {
            ++failures;
            return;
          }
          r->data = absl::StrCat(r->version);  // any change; versions count the writes
          absl::StatusOr<Record> u = store.Update(*r);
          if (u.ok()) break;
          if (u.status().code() != absl::StatusCode::kAborted) {
            ++failures;
            return;
          }
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
  absl::StatusOr<Record> final_record = a->Get("job", "job_1", "");
  ASSERT_TRUE(final_record.ok());
  EXPECT_EQ(final_record->version, 2 + kThreads * kIncrements);
}

TEST(PostgresJobStoreTest, ReopeningKeepsRecordsAndVersions) {
  ASSERT_NE(Server(), nullptr);
  const PostgresJobStoreOptions o = OptionsFor(NewSchema());
  Record written;
  {
    std::unique_ptr<JobStore> store = Open(o);
    ASSERT_NE(store, nullptr);
    absl::StatusOr<Record> r = store->Create(NewJob("job_7"));
    ASSERT_TRUE(r.ok());
    r->state = "SUCCEEDED";
    r = store->Update(*r);
    ASSERT_TRUE(r.ok());
    written = *r;
  }
  std::unique_ptr<JobStore> store = Open(o);
  ASSERT_NE(store, nullptr);
  absl::StatusOr<Record> read = store->Get("job", "job_7", "alice");
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->version, 2);
  EXPECT_EQ(read->state, "SUCCEEDED");
  EXPECT_EQ(read->create_time_us, written.create_time_us);
  EXPECT_EQ(read->update_time_us, written.update_time_us);
}

TEST(PostgresJobStoreTest, NewerSchemaVersionIsRefused) {
  ASSERT_NE(Server(), nullptr);
  const std::string schema = NewSchema();
  ASSERT_NE(Open(OptionsFor(schema)), nullptr);
  ASSERT_EQ(RawExec(absl::StrCat("UPDATE ", schema, ".schema_version SET version = 99")), "");
  absl::StatusOr<std::unique_ptr<JobStore>> store = OpenPostgresJobStore(OptionsFor(schema));
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(store.status().message(), HasSubstr("schema version 99, newer than the 1"));
}

TEST(PostgresJobStoreTest, DatabaseRestartFailsCallsWithUnavailableThenRecovers) {
  ASSERT_NE(Server(), nullptr);
  PostgresJobStoreOptions o = OptionsFor(NewSchema());
  o.pool_size = 2;
  std::unique_ptr<JobStore> store = Open(o);
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->Create(NewJob("job_r")).ok());

  ASSERT_TRUE(Server()->Stop().ok());
  absl::StatusOr<Record> down = store->Get("job", "job_r", "alice");
  EXPECT_EQ(down.status().code(), absl::StatusCode::kUnavailable) << down.status();
  absl::StatusOr<Record> write = store->Create(NewJob("job_s"));
  EXPECT_EQ(write.status().code(), absl::StatusCode::kUnavailable) << write.status();

  ASSERT_TRUE(Server()->Restart().ok());
  // Both pooled connections are stale now; reads re-connect on their own.
  for (int i = 0; i < 4; ++i) {
    absl::StatusOr<Record> up = store->Get("job", "job_r", "alice");
    ASSERT_TRUE(up.ok()) << "read " << i << ": " << up.status();
    EXPECT_EQ(up->state, "QUEUED");
  }
  absl::StatusOr<Record> created = store->Create(NewJob("job_s"));
  EXPECT_TRUE(created.ok()) << created.status();
}

TEST(PostgresJobStoreTest, UnreachableServerIsUnavailableAndNamesIt) {
  PostgresJobStoreOptions o;
  o.conninfo = "postgresql://avatar@127.0.0.1:1/avatar";  // nothing listens on port 1
  o.connect_timeout_s = 2;
  absl::StatusOr<std::unique_ptr<JobStore>> store = OpenPostgresJobStore(o);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(store.status().message(), HasSubstr("cannot connect to the job store"));
  EXPECT_THAT(store.status().message(), HasSubstr("127.0.0.1:1"));
}

TEST(PostgresJobStoreTest, BadOptionsAreInvalidArgument) {
  PostgresJobStoreOptions o;
  EXPECT_THAT(o.Validate().message(), HasSubstr("job store connection string is empty"));
  o.conninfo = "host=db port";
  EXPECT_THAT(o.Validate().message(), HasSubstr("does not parse"));
  o.conninfo = "postgresql://avatar@db/avatar";
  EXPECT_TRUE(o.Validate().ok());
  o.schema = "Jobs; DROP TABLE x";
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(o.Validate().message(), HasSubstr("lowercase letters"));
  o.schema = "avatar";
  o.pool_size = 0;
  EXPECT_THAT(o.Validate().message(), HasSubstr("pool_size 0"));
  EXPECT_TRUE(IsPostgresConninfo("postgresql://db/avatar"));
  EXPECT_TRUE(IsPostgresConninfo("postgres://db/avatar"));
  EXPECT_FALSE(IsPostgresConninfo("/var/lib/avatar/jobs.sqlite"));
}

}  // namespace
}  // namespace avatar

// SQLite-backend specifics: durability across restarts, WAL mode, several connections on one
// file, schema versioning and option validation.
#include "common/jobstore/sqlite_job_store.h"

#include <sqlite3.h>

#include <atomic>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/testing/test_dirs.h"
#include "gtest/gtest.h"

namespace avatar {
namespace {

Record NewRecord(const std::string& id, const std::string& tenant, const std::string& alt = "") {
  Record r;
  r.kind = "job";
  r.id = id;
  r.tenant = tenant;
  r.alt_key = alt;
  r.state = "QUEUED";
  r.data = "0";
  return r;
}

// Runs a query on a separate raw connection and returns the first column of the first row.
std::string RawQuery(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  std::string out;
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK)
      << sqlite3_errmsg(db);
  const int rc = sqlite3_step(stmt);
  if (rc == SQLITE_ROW && sqlite3_column_text(stmt, 0) != nullptr) {
    out = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
  }
  EXPECT_TRUE(rc == SQLITE_ROW || rc == SQLITE_DONE) << sqlite3_errmsg(db);
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return out;
}

class SqliteJobStoreTest : public ::testing::Test {
 protected:
  void SetUp() override { path_ = NewTestDir("sqlite") + "/jobs.db"; }

  std::unique_ptr<JobStore> Open() {
    SqliteJobStoreOptions options;
    options.path = path_;
    auto store = OpenSqliteJobStore(options);
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? std::move(store).value() : nullptr;
  }

  std::string path_;
};

TEST_F(SqliteJobStoreTest, RestartKeepsRecordsAndVersions) {
  std::vector<Record> written;
  {
    auto store = Open();
    ASSERT_NE(store, nullptr);
    for (int i = 0; i < 30; ++i) {
      auto r = store->Create(NewRecord(absl::StrCat("job_", i), i % 2 ? "alice" : "bob",
                                       absl::StrCat("alt", i)));
      ASSERT_TRUE(r.ok()) << r.status();
      // Give record i exactly i % 4 updates.
      for (int u = 0; u < i % 4; ++u) {
        r->data = absl::StrCat("update ", u);
        r = store->Update(*r);
        ASSERT_TRUE(r.ok()) << r.status();
      }
      written.push_back(*r);
    }
  }
  auto store = Open();
  ASSERT_NE(store, nullptr);
  for (const Record& w : written) {
    auto r = store->Get("job", w.id, w.tenant);
    ASSERT_TRUE(r.ok()) << w.id << ": " << r.status();
    EXPECT_EQ(r->version, w.version);
    EXPECT_EQ(r->data, w.data);
    EXPECT_EQ(r->alt_key, w.alt_key);
    EXPECT_EQ(r->create_time_us, w.create_time_us);
    EXPECT_EQ(r->update_time_us, w.update_time_us);
  }
  // Constraints survive the restart too.
  EXPECT_EQ(store->Create(NewRecord("other", "bob", "alt0")).status().code(),
            absl::StatusCode::kAlreadyExists);
  auto page = store->List("job", "alice", 1000, "");
  ASSERT_TRUE(page.ok());
  ASSERT_EQ(page->records.size(), 15u);
  EXPECT_EQ(page->records.front().id, "job_29");
  EXPECT_EQ(page->records.back().id, "job_1");
}

TEST_F(SqliteJobStoreTest, WalModeIsOn) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->Create(NewRecord("j", "t")).ok());
  EXPECT_EQ(RawQuery(path_, "PRAGMA journal_mode"), "wal");
  EXPECT_TRUE(std::filesystem::exists(path_ + "-wal"));
  EXPECT_EQ(RawQuery(path_, "SELECT MAX(version) FROM schema_version"),
            absl::StrCat(kSqliteJobStoreSchemaVersion));
  // The alt-key index is partial: empty alt keys are not constrained.
  EXPECT_NE(RawQuery(path_, "SELECT sql FROM sqlite_master WHERE name = 'records_alt_key'")
                .find("WHERE alt_key != ''"),
            std::string::npos);
}

TEST_F(SqliteJobStoreTest, TwoStoresOnOneFileSeeEachOthersWrites) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  auto created = a->Create(NewRecord("shared", "alice", "idem"));
  ASSERT_TRUE(created.ok());
  auto seen = b->Get("job", "shared", "alice");
  ASSERT_TRUE(seen.ok()) << seen.status();
  seen->state = "RUNNING";
  ASSERT_TRUE(b->Update(*seen).ok());
  auto in_a = a->Get("job", "shared", "alice");
  ASSERT_TRUE(in_a.ok());
  EXPECT_EQ(in_a->state, "RUNNING");
  EXPECT_EQ(in_a->version, 2);
  // The CAS and the unique constraints hold across connections.
  created->state = "FAILED";
  auto stale = a->Update(*created);
  EXPECT_EQ(stale.status().code(), absl::StatusCode::kAborted) << stale.status();
  EXPECT_EQ(b->Create(NewRecord("dup", "alice", "idem")).status().code(),
            absl::StatusCode::kAlreadyExists);
  auto by_alt = b->GetByAltKey("job", "alice", "idem");
  ASSERT_TRUE(by_alt.ok());
  EXPECT_EQ(by_alt->id, "shared");
}

TEST_F(SqliteJobStoreTest, ConcurrentUpdatesThroughTwoConnections) {
  auto a = Open();
  auto b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(a->Create(NewRecord("counter", "alice")).ok());
  constexpr int kThreadsPerStore = 4, kIncrements = 20;
  std::atomic<int> errors{0};
  std::vector<std::thread> threads;
  for (JobStore* store : {a.get(), b.get()}) {
    for (int t = 0; t < kThreadsPerStore; ++t) {
      threads.emplace_back([store, &errors] {
        for (int i = 0; i < kIncrements; ++i) {
          while (true) {
            auto r = store->Get("job", "counter", "alice");
            int64_t n = 0;
            if (!r.ok() || !absl::SimpleAtoi(r->data, &n)) {
              ++errors;
              return;
            }
            r->data = absl::StrCat(n + 1);
            auto updated = store->Update(*r);
            if (updated.ok()) break;
            if (!absl::IsAborted(updated.status())) {
              ++errors;
              return;
            }
          }
        }
      });
    }
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(errors.load(), 0);
  auto final_record = b->Get("job", "counter", "");
  ASSERT_TRUE(final_record.ok());
  EXPECT_EQ(final_record->data, absl::StrCat(2 * kThreadsPerStore * kIncrements));
}

TEST_F(SqliteJobStoreTest, NewerSchemaVersionIsRefused) {
  ASSERT_NE(Open(), nullptr);
  RawQuery(path_, "INSERT INTO schema_version (version) VALUES (2)");
  SqliteJobStoreOptions options;
  options.path = path_;
  auto store = OpenSqliteJobStore(options);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(std::string(store.status().message()).find("schema version 2"), std::string::npos)
      << store.status();
}

TEST_F(SqliteJobStoreTest, MissingDirectoryIsReported) {
  SqliteJobStoreOptions options;
  options.path = path_ + ".d/no/such/dir/jobs.db";
  auto store = OpenSqliteJobStore(options);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_NE(std::string(store.status().message()).find(options.path), std::string::npos);
}

TEST(SqliteJobStoreOptionsTest, ValidateNamesTheProblem) {
  struct Bad {
    SqliteJobStoreOptions options;
    const char* reason;
  };
  Bad cases[3];
  cases[0].reason = "path is empty";
  cases[1].options.path = ":memory:";
  cases[1].reason = "NewMemoryJobStore";
  cases[2].options.path = "/tmp/x.db";
  cases[2].options.busy_timeout_ms = -1;
  cases[2].reason = "busy_timeout_ms";
  for (const Bad& bad : cases) {
    absl::Status status = bad.options.Validate();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(std::string(status.message()).find(bad.reason), std::string::npos) << status;
    EXPECT_EQ(OpenSqliteJobStore(bad.options).status().code(),
              absl::StatusCode::kInvalidArgument);
  }
}

}  // namespace
}  // namespace avatar

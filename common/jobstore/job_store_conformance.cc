// JobStore conformance suite: CRUD, alt-key uniqueness, tenant scoping, optimistic updates,
// paging and concurrency, identical for every backend.
#include "common/jobstore/job_store_conformance.h"

#include <atomic>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "gtest/gtest.h"

namespace avatar {
namespace {

absl::Status StatusOf(const absl::Status& status) { return status; }
template <typename T>
absl::Status StatusOf(const absl::StatusOr<T>& status_or) {
  return status_or.status();
}

#define JS_CONCAT_INNER_(a, b) a##b
#define JS_CONCAT_(a, b) JS_CONCAT_INNER_(a, b)
#define JS_ASSERT_OK(expr)                                        \
  do {                                                            \
    const ::absl::Status js_status_ = StatusOf(expr);             \
    ASSERT_TRUE(js_status_.ok()) << #expr << ": " << js_status_;  \
  } while (0)
#define JS_EXPECT_ERROR(expr, want_code, want_substr)                                  \
  do {                                                                                 \
    const ::absl::Status js_status_ = StatusOf(expr);                                  \
    EXPECT_EQ(js_status_.code(), want_code) << #expr << ": " << js_status_;            \
    EXPECT_NE(std::string(js_status_.message()).find(want_substr), std::string::npos)  \
        << #expr << ": message \"" << js_status_.message() << "\" lacks \""            \
        << want_substr << "\"";                                                        \
  } while (0)
#define JS_ASSIGN_OR_FAIL(lhs, expr) JS_ASSIGN_OR_FAIL_IMPL_(JS_CONCAT_(js_so_, __LINE__), lhs, expr)
#define JS_ASSIGN_OR_FAIL_IMPL_(so, lhs, expr)         \
  auto so = (expr);                                    \
  ASSERT_TRUE(so.ok()) << #expr << ": " << so.status(); \
  lhs = std::move(so).value()

constexpr int kThreads = 8;

Record MakeRecord(std::string kind, std::string id, std::string tenant,
                  std::string alt_key = "", std::string state = "QUEUED",
                  std::string data = "payload") {
  Record r;
  r.kind = std::move(kind);
  r.id = std::move(id);
  r.tenant = std::move(tenant);
  r.alt_key = std::move(alt_key);
  r.state = std::move(state);
  r.data = std::move(data);
  return r;
}

std::vector<std::string> Ids(const std::vector<Record>& records) {
  std::vector<std::string> ids;
  for (const Record& r : records) ids.push_back(r.id);
  return ids;
}

void CreateAndGet(JobStore& store) {
  Record in = MakeRecord("job", "job_1", "alice", "idem-1", "RUNNING",
                         std::string("bin\0ary\xff", 8));
  in.version = 77;  // ignored: the store sets version and times
  JS_ASSIGN_OR_FAIL(Record created, store.Create(in));
  EXPECT_EQ(created.version, 1);
  EXPECT_GT(created.create_time_us, 0);
  EXPECT_EQ(created.update_time_us, created.create_time_us);
  JS_ASSIGN_OR_FAIL(Record got, store.Get("job", "job_1", "alice"));
  EXPECT_EQ(got.kind, "job");
  EXPECT_EQ(got.id, "job_1");
  EXPECT_EQ(got.tenant, "alice");
  EXPECT_EQ(got.alt_key, "idem-1");
  EXPECT_EQ(got.state, "RUNNING");
  EXPECT_EQ(got.data, std::string("bin\0ary\xff", 8));
  EXPECT_EQ(got.version, 1);
  EXPECT_EQ(got.create_time_us, created.create_time_us);
  JS_ASSIGN_OR_FAIL(Record any_tenant, store.Get("job", "job_1", ""));
  EXPECT_EQ(any_tenant.id, "job_1");
  JS_ASSIGN_OR_FAIL(Record by_alt, store.GetByAltKey("job", "alice", "idem-1"));
  EXPECT_EQ(by_alt.id, "job_1");
  JS_ASSIGN_OR_FAIL(Record empty_data, store.Create(MakeRecord("job", "job_2", "alice", "", "", "")));
  JS_ASSIGN_OR_FAIL(Record got_empty, store.Get("job", "job_2", "alice"));
  EXPECT_EQ(got_empty.data, "");
  EXPECT_EQ(got_empty.state, "");
}

void DuplicateIdAlreadyExists(JobStore& store) {
  JS_ASSERT_OK(store.Create(MakeRecord("job", "dup", "alice")));
  JS_EXPECT_ERROR(store.Create(MakeRecord("job", "dup", "bob")),
                  absl::StatusCode::kAlreadyExists, "dup");
  JS_ASSERT_OK(store.Create(MakeRecord("video", "dup", "alice")));  // ids are per kind
  JS_ASSIGN_OR_FAIL(Record kept, store.Get("job", "dup", ""));
  EXPECT_EQ(kept.tenant, "alice");
}

void AltKeyUniquePerKindAndTenant(JobStore& store) {
  JS_ASSERT_OK(store.Create(MakeRecord("job", "a1", "alice", "key")));
  JS_EXPECT_ERROR(store.Create(MakeRecord("job", "a2", "alice", "key")),
                  absl::StatusCode::kAlreadyExists, "alt_key");
  JS_EXPECT_ERROR(store.Get("job", "a2", ""), absl::StatusCode::kNotFound, "a2");
  JS_ASSERT_OK(store.Create(MakeRecord("job", "b1", "bob", "key")));     // other tenant
  JS_ASSERT_OK(store.Create(MakeRecord("upload", "u1", "alice", "key")));  // other kind
  for (const char* id : {"e1", "e2", "e3"}) {  // empty alt keys never collide
    JS_ASSERT_OK(store.Create(MakeRecord("job", id, "alice", "")));
  }
  JS_ASSIGN_OR_FAIL(Record alice, store.GetByAltKey("job", "alice", "key"));
  EXPECT_EQ(alice.id, "a1");
  JS_ASSIGN_OR_FAIL(Record bob, store.GetByAltKey("job", "bob", "key"));
  EXPECT_EQ(bob.id, "b1");
  JS_EXPECT_ERROR(store.GetByAltKey("job", "carol", "key"), absl::StatusCode::kNotFound, "key");
  JS_EXPECT_ERROR(store.GetByAltKey("job", "alice", "other"), absl::StatusCode::kNotFound,
                  "other");
  JS_EXPECT_ERROR(store.GetByAltKey("job", "alice", ""), absl::StatusCode::kInvalidArgument,
                  "alt_key");
  // Deleting the holder frees the key.
  JS_ASSERT_OK(store.Delete("job", "a1", "alice"));
  JS_ASSERT_OK(store.Create(MakeRecord("job", "a3", "alice", "key")));
  JS_ASSIGN_OR_FAIL(Record again, store.GetByAltKey("job", "alice", "key"));
  EXPECT_EQ(again.id, "a3");
}

void TenantScoping(JobStore& store) {
  JS_ASSIGN_OR_FAIL(Record created, store.Create(MakeRecord("job", "t1", "alice", "k1")));
  JS_EXPECT_ERROR(store.Get("job", "t1", "mallory"), absl::StatusCode::kNotFound, "t1");
  JS_EXPECT_ERROR(store.GetByAltKey("job", "mallory", "k1"), absl::StatusCode::kNotFound, "k1");
  Record update = created;
  update.tenant = "mallory";
  update.state = "HIJACKED";
  JS_EXPECT_ERROR(store.Update(update), absl::StatusCode::kNotFound, "t1");
  JS_EXPECT_ERROR(store.Delete("job", "t1", "mallory"), absl::StatusCode::kNotFound, "t1");
  JS_ASSIGN_OR_FAIL(RecordPage mallory, store.List("job", "mallory", 10, ""));
  EXPECT_TRUE(mallory.records.empty());
  JS_ASSIGN_OR_FAIL(Record still, store.Get("job", "t1", "alice"));
  EXPECT_EQ(still.state, "QUEUED");
  EXPECT_EQ(still.version, 1);
}

void UpdateCompareAndSet(JobStore& store) {
  JS_ASSIGN_OR_FAIL(Record v1, store.Create(MakeRecord("job", "cas", "alice", "alt")));
  Record change = v1;
  change.state = "RUNNING";
  change.data = "progress 10%";
  change.alt_key = "ignored";  // Update replaces state and data only
  JS_ASSIGN_OR_FAIL(Record v2, store.Update(change));
  EXPECT_EQ(v2.version, 2);
  EXPECT_EQ(v2.state, "RUNNING");
  EXPECT_EQ(v2.data, "progress 10%");
  EXPECT_EQ(v2.alt_key, "alt");
  EXPECT_EQ(v2.tenant, "alice");
  EXPECT_EQ(v2.create_time_us, v1.create_time_us);
  EXPECT_GT(v2.update_time_us, v1.update_time_us);
  // A writer still holding v1 loses.
  Record stale = v1;
  stale.state = "FAILED";
  JS_EXPECT_ERROR(store.Update(stale), absl::StatusCode::kAborted, "version");
  JS_ASSIGN_OR_FAIL(Record now, store.Get("job", "cas", "alice"));
  EXPECT_EQ(now.version, 2);
  EXPECT_EQ(now.state, "RUNNING");
  // Internal callers may update without a tenant.
  Record internal = now;
  internal.tenant = "";
  internal.state = "SUCCEEDED";
  JS_ASSIGN_OR_FAIL(Record v3, store.Update(internal));
  EXPECT_EQ(v3.version, 3);
  EXPECT_EQ(v3.tenant, "alice");
  Record missing = MakeRecord("job", "nope", "alice");
  missing.version = 1;
  JS_EXPECT_ERROR(store.Update(missing), absl::StatusCode::kNotFound, "nope");
  Record unversioned = now;
  unversioned.version = 0;
  JS_EXPECT_ERROR(store.Update(unversioned), absl::StatusCode::kInvalidArgument, "version");
}

void DeleteRecord(JobStore& store) {
  JS_ASSERT_OK(store.Create(MakeRecord("job", "d1", "alice")));
  JS_ASSERT_OK(store.Create(MakeRecord("job", "d2", "alice")));
  JS_ASSERT_OK(store.Delete("job", "d1", "alice"));
  JS_EXPECT_ERROR(store.Get("job", "d1", "alice"), absl::StatusCode::kNotFound, "d1");
  JS_EXPECT_ERROR(store.Delete("job", "d1", "alice"), absl::StatusCode::kNotFound, "d1");
  JS_ASSIGN_OR_FAIL(RecordPage page, store.List("job", "alice", 10, ""));
  EXPECT_EQ(Ids(page.records), std::vector<std::string>{"d2"});
  JS_ASSERT_OK(store.Delete("job", "d2", ""));  // internal delete without tenant
  JS_ASSIGN_OR_FAIL(Record recreated, store.Create(MakeRecord("job", "d1", "alice")));
  EXPECT_EQ(recreated.version, 1);
}

// Pages through List, checking each page's size and the newest-first order.
std::vector<std::string> ListAll(JobStore& store, const std::string& kind,
                                 const std::string& tenant, int page_size, int* pages) {
  std::vector<std::string> ids;
  std::string token;
  int64_t last_time = INT64_MAX;
  *pages = 0;
  do {
    auto page = store.List(kind, tenant, page_size, token);
    EXPECT_TRUE(page.ok()) << page.status();
    if (!page.ok()) break;
    ++*pages;
    EXPECT_LE(static_cast<int>(page->records.size()), page_size);
    for (const Record& r : page->records) {
      EXPECT_LT(r.create_time_us, last_time) << "not strictly newest first at " << r.id;
      last_time = r.create_time_us;
      ids.push_back(r.id);
    }
    token = page->next_page_token;
    if (*pages > 1000) break;
  } while (!token.empty());
  return ids;
}

void ListPagesNewestFirst(JobStore& store) {
  std::vector<std::string> alice_newest_first;
  for (int i = 0; i < 23; ++i) {
    // Ids deliberately not in creation order: the order must come from create time.
    const std::string id = absl::StrFormat("job_%02d", (i * 7) % 23);
    JS_ASSERT_OK(store.Create(MakeRecord("job", id, "alice")));
    alice_newest_first.insert(alice_newest_first.begin(), id);
    if (i % 4 == 0) JS_ASSERT_OK(store.Create(MakeRecord("job", id + "_bob", "bob")));
  }
  JS_ASSERT_OK(store.Create(MakeRecord("video", "v", "alice")));
  int pages = 0;
  EXPECT_EQ(ListAll(store, "job", "alice", 5, &pages), alice_newest_first);
  EXPECT_EQ(pages, 5);  // 5+5+5+5+3
  EXPECT_EQ(ListAll(store, "job", "alice", 23, &pages), alice_newest_first);
  EXPECT_EQ(pages, 1) << "an exactly full page has no next token";
  EXPECT_EQ(ListAll(store, "job", "alice", 1000, &pages), alice_newest_first);
  const std::vector<std::string> everyone = ListAll(store, "job", "", 7, &pages);
  EXPECT_EQ(everyone.size(), 23u + 6u);
  EXPECT_EQ(std::set<std::string>(everyone.begin(), everyone.end()).size(), everyone.size());
  JS_EXPECT_ERROR(store.List("job", "alice", 0, ""), absl::StatusCode::kInvalidArgument,
                  "page_size");
  JS_EXPECT_ERROR(store.List("job", "alice", 1001, ""), absl::StatusCode::kInvalidArgument,
                  "page_size");
  JS_EXPECT_ERROR(store.List("job", "alice", 5, "not a token!"),
                  absl::StatusCode::kInvalidArgument, "page token");
  JS_ASSIGN_OR_FAIL(RecordPage first, store.List("job", "alice", 5, ""));
  ASSERT_FALSE(first.next_page_token.empty());
  JS_EXPECT_ERROR(store.List("job", "bob", 5, first.next_page_token),
                  absl::StatusCode::kInvalidArgument, "page token");
}

void ListPagingStableUnderInserts(JobStore& store) {
  for (int i = 0; i < 10; ++i) {
    JS_ASSERT_OK(store.Create(MakeRecord("job", absl::StrCat("old", (i * 3) % 10), "alice")));
  }
  JS_ASSIGN_OR_FAIL(RecordPage first, store.List("job", "alice", 4, ""));
  // Newer records created while paging must not shift later pages (no dup, no gap).
  for (int i = 0; i < 5; ++i) {
    JS_ASSERT_OK(store.Create(MakeRecord("job", absl::StrCat("new", i), "alice")));
  }
  std::vector<std::string> seen = Ids(first.records);
  std::string token = first.next_page_token;
  while (!token.empty()) {
    JS_ASSIGN_OR_FAIL(RecordPage page, store.List("job", "alice", 4, token));
    for (const std::string& id : Ids(page.records)) seen.push_back(id);
    token = page.next_page_token;
  }
  std::vector<std::string> want;
  for (int i = 9; i >= 0; --i) want.push_back(absl::StrCat("old", (i * 3) % 10));
  EXPECT_EQ(seen, want);
}

void ListByStateAcrossTenants(JobStore& store) {
  JS_ASSERT_OK(store.Create(MakeRecord("job", "q1", "alice", "", "QUEUED")));
  JS_ASSERT_OK(store.Create(MakeRecord("job", "r2", "bob", "", "RUNNING")));
  JS_ASSERT_OK(store.Create(MakeRecord("job", "s1", "alice", "", "SUCCEEDED")));
  JS_ASSERT_OK(store.Create(MakeRecord("job", "r1", "carol", "", "RUNNING")));
  JS_ASSERT_OK(store.Create(MakeRecord("video", "rv", "alice", "", "RUNNING")));
  JS_ASSIGN_OR_FAIL(std::vector<Record> active,
                    store.ListByState("job", {"RUNNING", "QUEUED", "RUNNING"}));
  EXPECT_EQ(Ids(active), (std::vector<std::string>{"r1", "r2", "q1"}));  // newest first
  JS_ASSIGN_OR_FAIL(Record r1, store.Get("job", "r1", ""));
  r1.state = "SUCCEEDED";
  JS_ASSERT_OK(store.Update(r1));
  JS_ASSIGN_OR_FAIL(std::vector<Record> running, store.ListByState("job", {"RUNNING"}));
  EXPECT_EQ(Ids(running), std::vector<std::string>{"r2"});
  JS_ASSIGN_OR_FAIL(std::vector<Record> none, store.ListByState("job", {}));
  EXPECT_TRUE(none.empty());
}

void InvalidRecordsRejected(JobStore& store) {
  JS_EXPECT_ERROR(store.Create(MakeRecord("", "x", "alice")), absl::StatusCode::kInvalidArgument,
                  "kind");
  JS_EXPECT_ERROR(store.Create(MakeRecord("job", "", "alice")),
                  absl::StatusCode::kInvalidArgument, "id");
  JS_EXPECT_ERROR(store.Create(MakeRecord("job", "a\nb", "alice")),
                  absl::StatusCode::kInvalidArgument, "control character");
  JS_EXPECT_ERROR(store.Create(MakeRecord("job", std::string(300, 'i'), "alice")),
                  absl::StatusCode::kInvalidArgument, "maximum");
  JS_EXPECT_ERROR(store.Create(MakeRecord("job", "x", std::string("te\0nant", 7))),
                  absl::StatusCode::kInvalidArgument, "tenant");
  JS_ASSIGN_OR_FAIL(RecordPage page, store.List("job", "", 10, ""));
  EXPECT_TRUE(page.records.empty());
}

void CreateTimesStrictlyIncrease(JobStore& store) {
  int64_t last = 0;
  for (int i = 0; i < 200; ++i) {
    JS_ASSIGN_OR_FAIL(Record r, store.Create(MakeRecord("job", absl::StrCat("fast", i), "t")));
    EXPECT_GT(r.create_time_us, last) << "record " << i;
    last = r.create_time_us;
  }
}

// 8 threads each add 1 to a counter in `data` 25 times with read-modify-write retry loops;
// optimistic concurrency must make the final count exact.
void ConcurrentReadModifyWrite(JobStore& store) {
  constexpr int kIncrementsPerThread = 25;
  JS_ASSERT_OK(store.Create(MakeRecord("job", "counter", "alice", "", "RUNNING", "0")));
  std::atomic<int> errors{0}, conflicts{0}, ready{0};
  std::atomic<bool> go{false};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&] {
      // Start together so the read-modify-write cycles really overlap.
      ++ready;
      while (!go.load()) std::this_thread::yield();
      for (int i = 0; i < kIncrementsPerThread; ++i) {
        while (true) {
          absl::StatusOr<Record> current = store.Get("job", "counter", "alice");
          int64_t count = 0;
          if (!current.ok() || !absl::SimpleAtoi(current->data, &count)) {
            ++errors;
            return;
          }
          current->data = absl::StrCat(count + 1);
          std::this_thread::yield();  // widen the window in which another thread can win
          absl::StatusOr<Record> updated = store.Update(*current);
          if (updated.ok()) break;
          if (!absl::IsAborted(updated.status())) {
            ++errors;
            return;
          }
          ++conflicts;
        }
      }
    });
  }
  while (ready.load() < kThreads) std::this_thread::yield();
  go = true;
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(errors.load(), 0);
  JS_ASSIGN_OR_FAIL(Record final_record, store.Get("job", "counter", "alice"));
  EXPECT_EQ(final_record.data, absl::StrCat(kThreads * kIncrementsPerThread))
      << conflicts.load() << " conflicts retried";
  EXPECT_EQ(final_record.version, 1 + kThreads * kIncrementsPerThread);
}

void ConcurrentCreatesOneAltKeyWins(JobStore& store) {
  std::atomic<int> wins{0}, duplicates{0}, others{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      absl::StatusOr<Record> r =
          store.Create(MakeRecord("job", absl::StrCat("racer", t), "alice", "same-request"));
      if (r.ok()) {
        ++wins;
      } else if (absl::IsAlreadyExists(r.status())) {
        ++duplicates;
      } else {
        ++others;
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(wins.load(), 1);
  EXPECT_EQ(duplicates.load(), kThreads - 1);
  EXPECT_EQ(others.load(), 0);
  JS_ASSIGN_OR_FAIL(RecordPage page, store.List("job", "alice", 100, ""));
  EXPECT_EQ(page.records.size(), 1u);
}

struct Case {
  const char* name;
  void (*body)(JobStore&);
};

const Case kCases[] = {
    {"CreateAndGet", CreateAndGet},
    {"DuplicateIdAlreadyExists", DuplicateIdAlreadyExists},
    {"AltKeyUniquePerKindAndTenant", AltKeyUniquePerKindAndTenant},
    {"TenantScoping", TenantScoping},
    {"UpdateCompareAndSet", UpdateCompareAndSet},
    {"DeleteRecord", DeleteRecord},
    {"ListPagesNewestFirst", ListPagesNewestFirst},
    {"ListPagingStableUnderInserts", ListPagingStableUnderInserts},
    {"ListByStateAcrossTenants", ListByStateAcrossTenants},
    {"InvalidRecordsRejected", InvalidRecordsRejected},
    {"CreateTimesStrictlyIncrease", CreateTimesStrictlyIncrease},
    {"ConcurrentReadModifyWrite", ConcurrentReadModifyWrite},
    {"ConcurrentCreatesOneAltKeyWins", ConcurrentCreatesOneAltKeyWins},
};

class ConformanceTest : public ::testing::Test {
 public:
  ConformanceTest(std::shared_ptr<const JobStoreConformanceOptions> options, Case c)
      : options_(std::move(options)), case_(c) {}
  void SetUp() override {
    ASSERT_TRUE(options_->factory) << "JobStoreConformanceOptions.factory is not set";
    store_ = options_->factory();
    ASSERT_NE(store_, nullptr) << "factory returned no store";
  }
  void TearDown() override { store_.reset(); }
  void TestBody() override { case_.body(*store_); }

 private:
  std::shared_ptr<const JobStoreConformanceOptions> options_;
  Case case_;
  std::unique_ptr<JobStore> store_;
};

}  // namespace

void RegisterJobStoreConformanceTests(const std::string& suite_name,
                                      JobStoreConformanceOptions options) {
  auto shared = std::make_shared<const JobStoreConformanceOptions>(std::move(options));
  for (const Case& c : kCases) {
    ::testing::RegisterTest(suite_name.c_str(), c.name, nullptr, nullptr, __FILE__, __LINE__,
                            [shared, c]() -> ::testing::Test* {
                              return new ConformanceTest(shared, c);
                            });
  }
}

}  // namespace avatar

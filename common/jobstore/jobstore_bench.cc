// SQLite JobStore latency/throughput: Get of an existing record, Update (CAS) of one record,
// Create, and a List page. Run:
//   jobstore_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// and read the medians (Get latency = time per iteration; Update throughput = items/s).
#include <stdlib.h>

#include <filesystem>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "benchmark/benchmark.h"
#include "common/jobstore/sqlite_job_store.h"

namespace avatar {
namespace {

// A payload the size of a typical serialized job proto.
constexpr size_t kDataBytes = 512;
constexpr int kPreloadedRecords = 10000;

struct BenchStore {
  std::string dir;
  std::unique_ptr<JobStore> store;

  BenchStore() {
    std::string pattern =
        std::filesystem::temp_directory_path().string() + "/jobstore_bench_XXXXXX";
    if (::mkdtemp(pattern.data()) == nullptr) std::abort();
    dir = pattern;
    SqliteJobStoreOptions options;
    options.path = dir + "/jobs.db";
    auto opened = OpenSqliteJobStore(options);
    if (!opened.ok()) std::abort();
    store = std::move(opened).value();
    for (int i = 0; i < kPreloadedRecords; ++i) {
      Record r;
      r.kind = "job";
      r.id = absl::StrCat("job_", i);
      r.tenant = absl::StrCat("tenant_", i % 10);
      r.alt_key = absl::StrCat("idem_", i);
      r.state = "QUEUED";
      r.data = std::string(kDataBytes, 'd');
      if (!store->Create(r).ok()) std::abort();
    }
  }
  ~BenchStore() {
    store.reset();
    std::filesystem::remove_all(dir);
  }
};

// One preloaded store shared by all benchmarks and repetitions (preloading takes seconds);
// Create adds to it and Update rewrites one record, neither changes what Get/List measure.
BenchStore& Shared() {
  static BenchStore bench;  // destroyed at exit, removing its directory
  return bench;
}

void BM_SqliteGet(benchmark::State& state) {
  BenchStore& bench = Shared();
  int i = 0;
  for (auto _ : state) {
    auto r = bench.store->Get("job", absl::StrCat("job_", (i++ * 7919) % kPreloadedRecords),
                              "");
    if (!r.ok()) state.SkipWithError("Get failed");
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SqliteGet)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_SqliteUpdate(benchmark::State& state) {
  BenchStore& bench = Shared();
  auto current = bench.store->Get("job", "job_42", "");
  if (!current.ok()) std::abort();
  Record record = *current;
  for (auto _ : state) {
    record.data[0] = static_cast<char>('a' + record.version % 26);
    auto updated = bench.store->Update(record);
    if (!updated.ok()) {
      state.SkipWithError("Update failed");
      break;
    }
    record = std::move(updated).value();
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SqliteUpdate)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_SqliteCreate(benchmark::State& state) {
  BenchStore& bench = Shared();
  static int i = 0;  // ids stay unique across repetitions
  for (auto _ : state) {
    Record r;
    r.kind = "job";
    r.id = absl::StrCat("new_", i++);
    r.tenant = "tenant_create";
    r.state = "QUEUED";
    r.data = std::string(kDataBytes, 'n');
    if (!bench.store->Create(r).ok()) state.SkipWithError("Create failed");
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SqliteCreate)->Unit(benchmark::kMicrosecond)->UseRealTime();

// One 50-record page of one tenant's 1000+ records (newest first).
void BM_SqliteListPage(benchmark::State& state) {
  BenchStore& bench = Shared();
  for (auto _ : state) {
    auto page = bench.store->List("job", "tenant_3", 50, "");
    if (!page.ok() || page->records.size() != 50) state.SkipWithError("List failed");
  }
  state.SetItemsProcessed(state.iterations() * 50);
}
BENCHMARK(BM_SqliteListPage)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace
}  // namespace avatar

BENCHMARK_MAIN();

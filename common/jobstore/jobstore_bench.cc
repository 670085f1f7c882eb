// JobStore latency/throughput, SQLite (/0) against PostgreSQL (/1, a local server this
// binary starts: postgres_test_server.h, loopback TCP, fsync and synchronous_commit off, as
// SQLite's synchronous=NORMAL skips the per-commit fsync too): Get of an existing record,
// Update (CAS) of one record, Create, and a List page. Run:
//   jobstore_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// and read the medians (Get latency = time per iteration; Update throughput = items/s).
#include <stdlib.h>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "benchmark/benchmark.h"
#include "common/jobstore/postgres_job_store.h"
#include "common/postgres/postgres_test_server.h"
#include "common/jobstore/sqlite_job_store.h"

namespace avatar {
namespace {

// A payload the size of a typical serialized job proto.
constexpr size_t kDataBytes = 512;
constexpr int kPreloadedRecords = 10000;

struct BenchStore {
  std::string dir;
  std::unique_ptr<PostgresTestServer> server;
  std::unique_ptr<JobStore> store;

  explicit BenchStore(bool postgres) {
    absl::StatusOr<std::unique_ptr<JobStore>> opened;
    if (postgres) {
      auto started = PostgresTestServer::Start();
      if (!started.ok()) {
        std::fprintf(stderr, "%s\n", started.status().ToString().c_str());
        std::abort();
      }
      server = std::move(started).value();
      PostgresJobStoreOptions options;
      options.conninfo = server->conninfo();
      opened = OpenPostgresJobStore(options);
    } else {
      std::string pattern =
          std::filesystem::temp_directory_path().string() + "/jobstore_bench_XXXXXX";
      if (::mkdtemp(pattern.data()) == nullptr) std::abort();
      dir = pattern;
      SqliteJobStoreOptions options;
      options.path = dir + "/jobs.db";
      opened = OpenSqliteJobStore(options);
    }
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
    if (!dir.empty()) std::filesystem::remove_all(dir);
  }
};

// One preloaded store per backend shared by all benchmarks and repetitions (preloading takes
// seconds); Create adds to it and Update rewrites one record, neither changes what Get/List
// measure.
BenchStore& Shared(const benchmark::State& state) {
  static BenchStore* stores[2] = {nullptr, nullptr};
  const int backend = static_cast<int>(state.range(0));
  if (stores[backend] == nullptr) stores[backend] = new BenchStore(backend == 1);
  return *stores[backend];
}

void BM_Get(benchmark::State& state) {
  BenchStore& bench = Shared(state);
  int i = 0;
  for (auto _ : state) {
    auto r = bench.store->Get("job", absl::StrCat("job_", (i++ * 7919) % kPreloadedRecords),
                              "");
    if (!r.ok()) state.SkipWithError("Get failed");
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Get)->ArgName("postgres")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_Update(benchmark::State& state) {
  BenchStore& bench = Shared(state);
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
BENCHMARK(BM_Update)->ArgName("postgres")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_Create(benchmark::State& state) {
  BenchStore& bench = Shared(state);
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
BENCHMARK(BM_Create)->ArgName("postgres")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();

// One 50-record page of one tenant's 1000+ records (newest first).
void BM_ListPage(benchmark::State& state) {
  BenchStore& bench = Shared(state);
  for (auto _ : state) {
    auto page = bench.store->List("job", "tenant_3", 50, "");
    if (!page.ok() || page->records.size() != 50) state.SkipWithError("List failed");
  }
  state.SetItemsProcessed(state.iterations() * 50);
}
BENCHMARK(BM_ListPage)->ArgName("postgres")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace
}  // namespace avatar

BENCHMARK_MAIN();

// ObjectStore throughput: 64 MiB objects written in 1 MiB appends (the filesystem store with
// its default fsync-on-commit) and read back in 1 MiB reads, and the latency of one
// frame-sized (32 KiB) Put, for the filesystem store and the S3 store (s3rver + PostgreSQL
// catalog started by this binary on loopback: what the S3 store's protocol costs here, not
// what a real S3 service does). Run:
//   objstore_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// and read the median bytes_per_second (BM_S3OrphanSweep: items_per_second, blobs swept).
#include <stdlib.h>

#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "benchmark/benchmark.h"
#include "common/objstore/fs_object_store.h"
#include "common/objstore/memory_object_store.h"
#include "common/objstore/s3_object_store.h"
#include "common/postgres/postgres_test_server.h"
#include "common/s3/s3_test_server.h"

namespace avatar {
namespace {

constexpr int64_t kObjectBytes = 64 << 20;
constexpr size_t kAppendBytes = 1 << 20;

std::string BenchRoot() {
  std::string pattern = std::filesystem::temp_directory_path().string() + "/objstore_bench_XXXXXX";
  if (::mkdtemp(pattern.data()) == nullptr) std::abort();
  return pattern;
}

std::unique_ptr<ObjectStore> OpenFs(const std::string& root, bool fsync) {
  FsObjectStoreOptions options;
  options.root = root;
  options.fsync = fsync;
  auto store = NewFsObjectStore(options);
  if (!store.ok()) std::abort();
  return std::move(store).value();
}

void PutObject(ObjectStore& store, const std::string& key, const std::string& chunk,
               benchmark::State& state) {
  auto writer = store.NewWriter(key);
  if (!writer.ok()) return state.SkipWithError(writer.status().ToString().c_str());
  for (int64_t done = 0; done < kObjectBytes; done += kAppendBytes) {
    if (!(*writer)->Append(chunk).ok()) return state.SkipWithError("Append failed");
  }
  if (!(*writer)->Commit().ok()) state.SkipWithError("Commit failed");
}

void GetObject(ObjectStore& store, const std::string& key, benchmark::State& state) {
  auto reader = store.NewReader(key);
  if (!reader.ok()) return state.SkipWithError(reader.status().ToString().c_str());
  std::string chunk;
  int64_t total = 0;
  do {
    if (!(*reader)->Read(kAppendBytes, &chunk).ok()) return state.SkipWithError("Read failed");
    total += static_cast<int64_t>(chunk.size());
  } while (!chunk.empty());
  if (total != kObjectBytes) state.SkipWithError("short read");
}

// arg 0: fsync (1) or not (0). Measures Put then Get of the same object.
void BM_FsPutGet64MiB(benchmark::State& state) {
  const std::string root = BenchRoot();
  auto store = OpenFs(root, state.range(0) != 0);
  const std::string chunk(kAppendBytes, 'x');
  for (auto _ : state) {
    PutObject(*store, "bench/object", chunk, state);
    GetObject(*store, "bench/object", state);
  }
  state.SetBytesProcessed(state.iterations() * 2 * kObjectBytes);
  store.reset();
  std::filesystem::remove_all(root);
}
BENCHMARK(BM_FsPutGet64MiB)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_FsPut64MiB(benchmark::State& state) {
  const std::string root = BenchRoot();
  auto store = OpenFs(root, true);
  const std::string chunk(kAppendBytes, 'x');
  for (auto _ : state) PutObject(*store, "bench/object", chunk, state);
  state.SetBytesProcessed(state.iterations() * kObjectBytes);
  store.reset();
  std::filesystem::remove_all(root);
}
BENCHMARK(BM_FsPut64MiB)->Unit(benchmark::kMillisecond)->UseRealTime();

// Reads are from the page cache right after the write: this measures the store's overhead,
// not the disk.
void BM_FsGet64MiB(benchmark::State& state) {
  const std::string root = BenchRoot();
  auto store = OpenFs(root, true);
  const std::string chunk(kAppendBytes, 'x');
  PutObject(*store, "bench/object", chunk, state);
  for (auto _ : state) GetObject(*store, "bench/object", state);
  state.SetBytesProcessed(state.iterations() * kObjectBytes);
  store.reset();
  std::filesystem::remove_all(root);
}
BENCHMARK(BM_FsGet64MiB)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_MemoryPutGet64MiB(benchmark::State& state) {
  auto store = NewMemoryObjectStore();
  const std::string chunk(kAppendBytes, 'x');
  for (auto _ : state) {
    PutObject(*store, "bench/object", chunk, state);
    GetObject(*store, "bench/object", state);
  }
  state.SetBytesProcessed(state.iterations() * 2 * kObjectBytes);
}
BENCHMARK(BM_MemoryPutGet64MiB)->Unit(benchmark::kMillisecond)->UseRealTime();

// Options for a store on the local servers, started once for the whole run.
S3ObjectStoreOptions S3Options() {
  static auto s3 = s3::S3TestServer::Start(AVATAR_SOURCE_DIR);
  static auto pg = PostgresTestServer::Start();
  if (!s3.ok() || !pg.ok()) std::abort();
  S3ObjectStoreOptions o;
  o.s3 = (*s3)->ClientOptions("bench");
  o.create_bucket = true;
  o.catalog_conninfo = (*pg)->conninfo();
  return o;
}

ObjectStore& S3Store() {
  static ObjectStore* store = [] {
    S3ObjectStoreOptions o = S3Options();
    o.retain_replaced_s = 0;  // overwritten blobs go at once: the bench rewrites one key
    auto opened = OpenS3ObjectStore(o);
    if (!opened.ok()) std::abort();
    return opened->release();
  }();
  return *store;
}

void BM_S3PutGet64MiB(benchmark::State& state) {
  ObjectStore& store = S3Store();
  const std::string chunk(kAppendBytes, 'x');
  for (auto _ : state) {
    PutObject(store, "bench/object", chunk, state);
    GetObject(store, "bench/object", state);
  }
  state.SetBytesProcessed(state.iterations() * 2 * kObjectBytes);
}
BENCHMARK(BM_S3PutGet64MiB)->Unit(benchmark::kMillisecond)->UseRealTime();

// Writes alone: 64 MiB in 1 MiB appends, committed (the upload path's cost to the store).
void BM_S3Put64MiB(benchmark::State& state) {
  ObjectStore& store = S3Store();
  const std::string chunk(kAppendBytes, 'x');
  for (auto _ : state) PutObject(store, "bench/object", chunk, state);
  state.SetBytesProcessed(state.iterations() * kObjectBytes);
}
BENCHMARK(BM_S3Put64MiB)->Unit(benchmark::kMillisecond)->UseRealTime();

// A 64 MiB object read in 4 MiB reads and written to another key as it is read: what an
// upload's finish does when it composes the parts into the video.
void BM_S3Copy64MiB(benchmark::State& state) {
  ObjectStore& store = S3Store();
  const std::string chunk(kAppendBytes, 'x');
  PutObject(store, "bench/source", chunk, state);
  std::string buf;
  for (auto _ : state) {
    auto reader = store.NewReader("bench/source");
    auto writer = store.NewWriter("bench/copy");
    if (!reader.ok() || !writer.ok()) return state.SkipWithError("open failed");
    do {
      if (!(*reader)->Read(4 << 20, &buf).ok()) return state.SkipWithError("Read failed");
      if (!(*writer)->Append(buf).ok()) return state.SkipWithError("Append failed");
    } while (!buf.empty());
    if (!(*writer)->Commit().ok()) state.SkipWithError("Commit failed");
  }
  state.SetBytesProcessed(state.iterations() * kObjectBytes);
}
BENCHMARK(BM_S3Copy64MiB)->Unit(benchmark::kMillisecond)->UseRealTime();

// One 32 KiB object (an extracted JPEG frame's size) per iteration, new keys: arg 0 the
// filesystem store (fsync), 1 the S3 store.
void BM_Put32KiB(benchmark::State& state) {
  std::string root;
  std::unique_ptr<ObjectStore> fs;
  if (state.range(0) == 0) {
    root = BenchRoot();
    fs = OpenFs(root, true);
  }
  ObjectStore& store = state.range(0) == 0 ? *fs : S3Store();
  const std::string frame(32 << 10, 'f');
  static int next = 0;
  for (auto _ : state) {
    if (!store.Put(absl::StrCat("frames/", next++, ".jpg"), frame).ok()) {
      state.SkipWithError("Put failed");
    }
  }
  state.SetItemsProcessed(state.iterations());
  fs.reset();
  if (!root.empty()) std::filesystem::remove_all(root);
}
BENCHMARK(BM_Put32KiB)->ArgName("s3")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();

// One orphan sweep (S3 listing merged with the catalog's blob names) over a prefix of N
// small objects, none old enough to delete: the pass's cost per blob. The objects are written
// once, before the timing.
void BM_S3OrphanSweep(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  static std::map<int, ObjectStore*> stores;
  ObjectStore*& store = stores[n];
  if (store == nullptr) {
    S3Store();  // starts the servers
    S3ObjectStoreOptions o = S3Options();
    o.blob_prefix = absl::StrCat("sweep", n, "/");
    o.catalog_schema = absl::StrCat("sweep", n);
    auto opened = OpenS3ObjectStore(o);
    if (!opened.ok()) std::abort();
    store = opened->release();
    for (int i = 0; i < n; ++i) {
      if (!store->Put(absl::StrCat("k/", i), "v").ok()) std::abort();
    }
  }
  for (auto _ : state) {
    auto stats = SweepOrphanBlobs(*store);
    if (!stats.ok() || stats->referenced != n) state.SkipWithError("sweep failed");
  }
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_S3OrphanSweep)->Arg(2000)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace avatar

BENCHMARK_MAIN();

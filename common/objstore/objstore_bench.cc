// Filesystem ObjectStore throughput: 64 MiB objects written in 1 MiB appends (with the
// default fsync-on-commit) and read back in 1 MiB reads. Run:
//   objstore_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// and read the median bytes_per_second.
#include <stdlib.h>

#include <filesystem>
#include <memory>
#include <string>

#include "benchmark/benchmark.h"
#include "common/objstore/fs_object_store.h"
#include "common/objstore/memory_object_store.h"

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

}  // namespace
}  // namespace avatar

BENCHMARK_MAIN();

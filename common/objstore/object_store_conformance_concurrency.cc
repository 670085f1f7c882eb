// ObjectStore conformance cases for concurrent writers, readers and conditional writes.
#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_format.h"
#include "common/objstore/object_store_conformance_internal.h"
#include "common/util/sha256.h"

namespace avatar {
namespace objstore_conformance {
namespace {

constexpr int kThreads = 8;

void ConcurrentWritersDifferentKeys(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  constexpr int kKeysPerThread = 6;
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < kKeysPerThread; ++k) {
        const std::string body = PatternBytes(65536 + t * 31 + k, 1000 + t * 100 + k);
        if (!store.Put(absl::StrFormat("conc/t%d/k%d", t, k), body).ok()) ++failures;
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(failures.load(), 0);
  for (int t = 0; t < kThreads; ++t) {
    for (int k = 0; k < kKeysPerThread; ++k) {
      OS_ASSIGN_OR_FAIL(std::string data, store.Get(absl::StrFormat("conc/t%d/k%d", t, k)));
      EXPECT_TRUE(data == PatternBytes(65536 + t * 31 + k, 1000 + t * 100 + k))
          << "thread " << t << " key " << k;
    }
  }
  OS_ASSIGN_OR_FAIL(ListResult all, store.List("conc/"));
  EXPECT_EQ(all.objects.size(), static_cast<size_t>(kThreads * kKeysPerThread));
}

// 8 writers overwrite one key while a reader keeps reading it: every read and the final
// object must be exactly one of the written values, with matching size and sha256.
void ConcurrentWritersSameKey(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  constexpr int kRounds = 4;
  std::vector<std::string> values;
  std::vector<std::string> hashes;
  for (int t = 0; t < kThreads; ++t) {
    values.push_back(PatternBytes(200000 + t, 500 + t));  // different sizes too
    hashes.push_back(Sha256Hex(values.back()));
  }
  auto index_of = [&](const std::string& data) {
    for (int t = 0; t < kThreads; ++t) {
      if (data == values[t]) return t;
    }
    return -1;
  };
  OS_ASSERT_OK(store.Put("hot", values[0]));
  std::atomic<bool> done{false};
  std::atomic<int> write_failures{0}, torn_reads{0}, reads{0};
  std::thread reader([&] {
    while (!done.load()) {
      auto reader = store.NewReader("hot");
      if (!reader.ok()) {
        ++torn_reads;
        continue;
      }
      const ObjectInfo info = (*reader)->info();
      std::string data, chunk;
      bool ok = true;
      while (true) {
        if (!(*reader)->Read(1 << 16, &chunk).ok()) {
          ok = false;
          break;
        }
        if (chunk.empty()) break;
        data += chunk;
      }
      if (!ok) continue;  // a backend may fail a reader whose generation was replaced
      const int t = index_of(data);
      if (t < 0 || info.sha256 != hashes[t] || info.size != static_cast<int64_t>(data.size())) {
        ++torn_reads;
      }
      ++reads;
    }
  });
  std::vector<std::thread> writers;
  for (int t = 0; t < kThreads; ++t) {
    writers.emplace_back([&, t] {
      for (int r = 0; r < kRounds; ++r) {
        if (!store.Put("hot", values[t]).ok()) ++write_failures;
      }
    });
  }
  for (std::thread& thread : writers) thread.join();
  done = true;
  reader.join();
  EXPECT_EQ(write_failures.load(), 0);
  EXPECT_EQ(torn_reads.load(), 0) << "of " << reads.load() << " reads";
  OS_ASSIGN_OR_FAIL(std::string final_data, store.Get("hot"));
  const int winner = index_of(final_data);
  ASSERT_GE(winner, 0) << "final object is none of the written values";
  OS_ASSIGN_OR_FAIL(ObjectInfo info, store.Stat("hot"));
  EXPECT_EQ(info.sha256, hashes[winner]);
  EXPECT_EQ(info.size, static_cast<int64_t>(values[winner].size()));
}

// Runs `attempt(t)` on 8 threads released together; returns how many succeeded and checks
// every loser got FAILED_PRECONDITION.
int RaceConditionalWrites(const std::function<absl::Status(int)>& attempt) {
  std::atomic<int> ready{0}, wins{0};
  std::atomic<bool> go{false};
  std::vector<absl::Status> results(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      ++ready;
      while (!go.load()) std::this_thread::yield();
      results[t] = attempt(t);
      if (results[t].ok()) ++wins;
    });
  }
  while (ready.load() < kThreads) std::this_thread::yield();
  go = true;
  for (std::thread& thread : threads) thread.join();
  for (int t = 0; t < kThreads; ++t) {
    if (!results[t].ok()) {
      EXPECT_EQ(results[t].code(), absl::StatusCode::kFailedPrecondition) << results[t];
    }
  }
  return wins.load();
}

void ConcurrentConditionalCreate(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  // Writers are opened and filled first so the race is on Commit itself.
  std::vector<std::unique_ptr<ObjectWriter>> writers;
  WriteOptions create_only;
  create_only.if_generation_match = 0;
  for (int t = 0; t < kThreads; ++t) {
    OS_ASSIGN_OR_FAIL(std::unique_ptr<ObjectWriter> writer, store.NewWriter("lock", create_only));
    OS_ASSERT_OK(writer->Append(absl::StrFormat("owner-%d", t)));
    writers.push_back(std::move(writer));
  }
  std::atomic<int> winner{-1};
  const int wins = RaceConditionalWrites([&](int t) {
    absl::Status status = writers[t]->Commit().status();
    if (status.ok()) winner = t;
    return status;
  });
  EXPECT_EQ(wins, 1);
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("lock"));
  EXPECT_EQ(data, absl::StrFormat("owner-%d", winner.load()));
}

void ConcurrentConditionalUpdate(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_ASSIGN_OR_FAIL(ObjectInfo base, store.Put("counter", "0"));
  WriteOptions match;
  match.if_generation_match = base.generation;
  std::atomic<int> winner{-1};
  const int wins = RaceConditionalWrites([&](int t) {
    absl::Status status = store.Put("counter", absl::StrFormat("%d", t + 1), match).status();
    if (status.ok()) winner = t;
    return status;
  });
  EXPECT_EQ(wins, 1);
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("counter"));
  EXPECT_EQ(data, absl::StrFormat("%d", winner.load() + 1));
  // Conditional deletes race the same way.
  OS_ASSIGN_OR_FAIL(ObjectInfo now, store.Stat("counter"));
  WriteOptions now_match;
  now_match.if_generation_match = now.generation;
  std::atomic<int> not_found{0};
  const int deletes = RaceConditionalWrites([&](int) {
    absl::Status status = store.Delete("counter", now_match);
    // A loser may see the object already gone: also a lost race, reported as such.
    if (absl::IsNotFound(status)) {
      ++not_found;
      return absl::FailedPreconditionError("lost to a concurrent delete");
    }
    return status;
  });
  EXPECT_EQ(deletes, 1);
  OS_EXPECT_ERROR(store.Stat("counter"), absl::StatusCode::kNotFound, "counter");
}

}  // namespace

std::vector<Case> ConcurrencyCases() {
  return {
      {"ConcurrentWritersDifferentKeys", ConcurrentWritersDifferentKeys},
      {"ConcurrentWritersSameKey", ConcurrentWritersSameKey},
      {"ConcurrentConditionalCreate", ConcurrentConditionalCreate},
      {"ConcurrentConditionalUpdate", ConcurrentConditionalUpdate},
  };
}

}  // namespace objstore_conformance
}  // namespace avatar

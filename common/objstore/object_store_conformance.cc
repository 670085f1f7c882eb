// ObjectStore conformance suite: registration plus the single-object cases (round trips,
// metadata, generations and preconditions, range reads, key validation).
#include "common/objstore/object_store_conformance.h"

#include <memory>
#include <random>
#include <utility>

#include "absl/time/clock.h"
#include "common/objstore/object_store_conformance_internal.h"
#include "common/util/sha256.h"
#include "gtest/gtest.h"

namespace avatar {
namespace objstore_conformance {

std::string PatternBytes(size_t size, uint32_t seed) {
  std::mt19937 rng(seed);
  std::string out(size, '\0');
  for (size_t i = 0; i < size; ++i) out[i] = static_cast<char>(rng() & 0xff);
  return out;
}

namespace {

// Stores report server/wall-clock times; allow for clock skew between test and backend.
constexpr absl::Duration kMaxClockSkew = absl::Minutes(10);

void PutGetEmpty(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_ASSIGN_OR_FAIL(ObjectInfo info, store.Put("empty", ""));
  EXPECT_EQ(info.key, "empty");
  EXPECT_EQ(info.size, 0);
  EXPECT_EQ(info.sha256, Sha256Hex(""));
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("empty"));
  EXPECT_EQ(data, "");
}

void PutGetSmall(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_ASSERT_OK(store.Put("dir/small.txt", "hello object store"));
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("dir/small.txt"));
  EXPECT_EQ(data, "hello object store");
}

void PutGetMultiAppend5MiB(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  constexpr size_t kChunk = 1 << 20;
  const std::string expected = PatternBytes(5 * kChunk + 123, /*seed=*/7);
  OS_ASSIGN_OR_FAIL(std::unique_ptr<ObjectWriter> writer, store.NewWriter("big/five_mib.bin"));
  for (size_t offset = 0; offset < expected.size(); offset += kChunk) {
    OS_ASSERT_OK(writer->Append(absl::string_view(expected).substr(offset, kChunk)));
  }
  EXPECT_EQ(writer->size(), static_cast<int64_t>(expected.size()));
  OS_ASSIGN_OR_FAIL(ObjectInfo info, writer->Commit());
  EXPECT_EQ(info.size, static_cast<int64_t>(expected.size()));
  EXPECT_EQ(info.sha256, Sha256Hex(expected));
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("big/five_mib.bin"));
  ASSERT_EQ(data.size(), expected.size());
  EXPECT_TRUE(data == expected) << "5 MiB object came back with different bytes";
}

void StatReportsSizeSha256AndTime(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  const std::string body = PatternBytes(4097, /*seed=*/11);
  const absl::Time before = absl::Now();
  OS_ASSIGN_OR_FAIL(ObjectInfo put, store.Put("a/b/c.bin", body));
  OS_ASSIGN_OR_FAIL(ObjectInfo stat, store.Stat("a/b/c.bin"));
  EXPECT_EQ(stat.key, "a/b/c.bin");
  EXPECT_EQ(stat.size, 4097);
  EXPECT_EQ(stat.sha256, Sha256Hex(body));
  EXPECT_EQ(stat.sha256.size(), 64u);
  EXPECT_GT(stat.generation, 0);
  EXPECT_EQ(stat.generation, put.generation);
  EXPECT_EQ(stat.sha256, put.sha256);
  EXPECT_GE(stat.updated, before - kMaxClockSkew);
  EXPECT_LE(stat.updated, absl::Now() + kMaxClockSkew);
}

void GenerationIncreasesOnEveryWrite(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  int64_t previous = 0;
  for (int i = 0; i < 5; ++i) {
    OS_ASSIGN_OR_FAIL(ObjectInfo info, store.Put("gen", std::string(i + 1, 'x')));
    EXPECT_GT(info.generation, previous) << "write " << i;
    previous = info.generation;
  }
  // Deleting and re-creating must not reuse an old generation either.
  OS_ASSERT_OK(store.Delete("gen"));
  OS_ASSIGN_OR_FAIL(ObjectInfo recreated, store.Put("gen", "again"));
  EXPECT_GT(recreated.generation, previous);
}

void OverwriteReplacesWholeObject(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_ASSERT_OK(store.Put("over", PatternBytes(100000, 1)));
  OS_ASSERT_OK(store.Put("over", "short"));
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("over"));
  EXPECT_EQ(data, "short");
  OS_ASSIGN_OR_FAIL(ObjectInfo info, store.Stat("over"));
  EXPECT_EQ(info.size, 5);
  EXPECT_EQ(info.sha256, Sha256Hex("short"));
}

void IfGenerationMatchZeroMeansAbsent(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  WriteOptions create_only;
  create_only.if_generation_match = 0;
  OS_ASSIGN_OR_FAIL(ObjectInfo first, store.Put("once", "first", create_only));
  OS_EXPECT_ERROR(store.Put("once", "second", create_only),
                  absl::StatusCode::kFailedPrecondition, "once");
  OS_ASSIGN_OR_FAIL(ObjectInfo after, store.Stat("once"));
  EXPECT_EQ(after.generation, first.generation);
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("once"));
  EXPECT_EQ(data, "first");
}

void IfGenerationMatchMismatch(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_ASSIGN_OR_FAIL(ObjectInfo v1, store.Put("cas", "v1"));
  WriteOptions stale;
  stale.if_generation_match = v1.generation + 12345;
  OS_EXPECT_ERROR(store.Put("cas", "v2", stale), absl::StatusCode::kFailedPrecondition,
                  "generation");
  WriteOptions current;
  current.if_generation_match = v1.generation;
  OS_ASSIGN_OR_FAIL(ObjectInfo v2, store.Put("cas", "v2", current));
  EXPECT_GT(v2.generation, v1.generation);
  // The old generation is now stale too.
  OS_EXPECT_ERROR(store.Put("cas", "v3", current), absl::StatusCode::kFailedPrecondition,
                  "generation");
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("cas"));
  EXPECT_EQ(data, "v2");
  // A generation > 0 on a missing key fails as well.
  WriteOptions some;
  some.if_generation_match = 5;
  OS_EXPECT_ERROR(store.Put("missing_cas", "x", some), absl::StatusCode::kFailedPrecondition,
                  "generation");
  OS_EXPECT_ERROR(store.Stat("missing_cas"), absl::StatusCode::kNotFound, "missing_cas");
}

void ConditionalDelete(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_ASSIGN_OR_FAIL(ObjectInfo info, store.Put("cdel", "x"));
  WriteOptions wrong;
  wrong.if_generation_match = info.generation + 1;
  OS_EXPECT_ERROR(store.Delete("cdel", wrong), absl::StatusCode::kFailedPrecondition,
                  "generation");
  WriteOptions absent;
  absent.if_generation_match = 0;
  OS_EXPECT_ERROR(store.Delete("cdel", absent), absl::StatusCode::kFailedPrecondition,
                  "cdel");
  OS_ASSERT_OK(store.Stat("cdel"));
  WriteOptions right;
  right.if_generation_match = info.generation;
  OS_EXPECT_OK(store.Delete("cdel", right));
  OS_EXPECT_ERROR(store.Stat("cdel"), absl::StatusCode::kNotFound, "cdel");
}

void UncommittedWriterLeavesNothing(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  {
    OS_ASSIGN_OR_FAIL(std::unique_ptr<ObjectWriter> writer, store.NewWriter("pending/x"));
    OS_ASSERT_OK(writer->Append(PatternBytes(70000, 3)));
    OS_EXPECT_ERROR(store.Stat("pending/x"), absl::StatusCode::kNotFound, "pending/x");
  }  // destroyed uncommitted
  OS_EXPECT_ERROR(store.Stat("pending/x"), absl::StatusCode::kNotFound, "pending/x");
  OS_ASSIGN_OR_FAIL(ListResult list, store.List(""));
  EXPECT_TRUE(list.objects.empty()) << "first listed: " << list.objects[0].key;
  // An abandoned overwrite leaves the previous object untouched.
  OS_ASSERT_OK(store.Put("kept", "original"));
  {
    OS_ASSIGN_OR_FAIL(std::unique_ptr<ObjectWriter> writer, store.NewWriter("kept"));
    OS_ASSERT_OK(writer->Append("replacement that is never committed"));
  }
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("kept"));
  EXPECT_EQ(data, "original");
}

void WriterUnusableAfterCommit(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_ASSIGN_OR_FAIL(std::unique_ptr<ObjectWriter> writer, store.NewWriter("done"));
  OS_ASSERT_OK(writer->Append("abc"));
  OS_ASSERT_OK(writer->Commit());
  EXPECT_FALSE(writer->Append("more").ok());
  EXPECT_FALSE(writer->Commit().ok());
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("done"));
  EXPECT_EQ(data, "abc");
}

void RangeReads(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  const std::string body = PatternBytes(1000, 5);
  OS_ASSERT_OK(store.Put("range", body));
  struct Expect {
    ByteRange range;
    std::string want;
  };
  const Expect cases[] = {
      {{100, 50}, body.substr(100, 50)},  // middle
      {{900, -1}, body.substr(900)},      // to the end
      {{990, 100}, body.substr(990)},     // length past the end is clipped
      {{0, 0}, ""},                       // empty range
      {{1000, -1}, ""},                   // offset == size
      {{1000, 10}, ""},
      {{0, -1}, body},
  };
  for (const Expect& c : cases) {
    OS_ASSIGN_OR_FAIL(std::string got, store.Get("range", c.range));
    EXPECT_TRUE(got == c.want) << "range offset=" << c.range.offset
                               << " length=" << c.range.length << " got " << got.size()
                               << " bytes, want " << c.want.size();
  }
  OS_EXPECT_ERROR(store.Get("range", {1001, -1}), absl::StatusCode::kOutOfRange, "1001");
  OS_EXPECT_ERROR(store.NewReader("range", {5000, 1}), absl::StatusCode::kOutOfRange, "5000");
  OS_EXPECT_ERROR(store.Get("range", {-1, 5}), absl::StatusCode::kInvalidArgument, "negative");
}

void StreamingReadInSmallChunks(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  const std::string body = PatternBytes(10007, 9);
  OS_ASSIGN_OR_FAIL(ObjectInfo put, store.Put("stream", body));
  OS_ASSIGN_OR_FAIL(std::unique_ptr<ObjectReader> reader, store.NewReader("stream", {3, 9000}));
  EXPECT_EQ(reader->info().size, put.size);
  EXPECT_EQ(reader->info().generation, put.generation);
  EXPECT_EQ(reader->info().sha256, put.sha256);
  std::string all, chunk = "stale";
  while (true) {
    OS_ASSERT_OK(reader->Read(7, &chunk));
    if (chunk.empty()) break;
    ASSERT_LE(chunk.size(), 7u);
    all += chunk;
  }
  EXPECT_TRUE(all == body.substr(3, 9000));
  OS_ASSERT_OK(reader->Read(7, &chunk));  // stays at EOF
  EXPECT_TRUE(chunk.empty());
}

// A reader is bound to one generation: a concurrent overwrite either leaves what it reads
// unchanged or makes it fail, but never mixes the two versions.
void ReaderSeesOneGeneration(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  const std::string v1 = PatternBytes(300000, 21), v2 = PatternBytes(300000, 22);
  OS_ASSERT_OK(store.Put("pinned", v1));
  OS_ASSIGN_OR_FAIL(std::unique_ptr<ObjectReader> reader, store.NewReader("pinned"));
  std::string got, chunk;
  OS_ASSERT_OK(reader->Read(1000, &chunk));
  got += chunk;
  OS_ASSERT_OK(store.Put("pinned", v2));
  while (true) {
    const absl::Status status = reader->Read(65536, &chunk);
    if (!status.ok()) return;  // allowed: the backend cannot serve an overwritten generation
    if (chunk.empty()) break;
    got += chunk;
  }
  EXPECT_TRUE(got == v1) << "reader mixed generations or lost bytes (" << got.size() << ")";
  OS_ASSIGN_OR_FAIL(std::string now, store.Get("pinned"));
  EXPECT_TRUE(now == v2);
}

void NotFoundCodes(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_EXPECT_ERROR(store.Get("no/such/key"), absl::StatusCode::kNotFound, "no/such/key");
  OS_EXPECT_ERROR(store.Stat("no/such/key"), absl::StatusCode::kNotFound, "no/such/key");
  OS_EXPECT_ERROR(store.NewReader("no/such/key"), absl::StatusCode::kNotFound, "no/such/key");
  OS_EXPECT_ERROR(store.Delete("no/such/key"), absl::StatusCode::kNotFound, "no/such/key");
  // A key that is only a path prefix of other keys is not an object.
  OS_ASSERT_OK(store.Put("no/such/key/child", "x"));
  OS_EXPECT_ERROR(store.Stat("no/such"), absl::StatusCode::kNotFound, "no/such");
  OS_EXPECT_ERROR(store.Get("no/such/key"), absl::StatusCode::kNotFound, "no/such/key");
}

void InvalidKeysRejected(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  struct Bad {
    std::string key;
    const char* reason;
  };
  const Bad cases[] = {
      {"", "empty"},
      {"/abs", "starts with '/'"},
      {"a/../b", "\"..\""},
      {"..", "\"..\""},
      {"a//b", "empty path segment"},
      {"a/", "empty path segment"},
      {"a/./b", "\".\""},
      {std::string("a\0b", 3), "NUL"},
      {std::string(1025, 'k'), "1025 bytes"},
      {"x/.~meta", "reserved"},
      {".~meta/y", "reserved"},
      {"has space", "space"},
      {"back\\slash", "'\\'"},
      {"semi;colon", "';'"},
  };
  for (const Bad& bad : cases) {
    SCOPED_TRACE("key of " + std::to_string(bad.key.size()) + " bytes: " + bad.key.substr(0, 40));
    OS_EXPECT_ERROR(ValidateKey(bad.key), absl::StatusCode::kInvalidArgument, bad.reason);
    OS_EXPECT_ERROR(store.NewWriter(bad.key), absl::StatusCode::kInvalidArgument, bad.reason);
    OS_EXPECT_ERROR(store.Put(bad.key, "x"), absl::StatusCode::kInvalidArgument, bad.reason);
    OS_EXPECT_ERROR(store.Get(bad.key), absl::StatusCode::kInvalidArgument, bad.reason);
    OS_EXPECT_ERROR(store.NewReader(bad.key), absl::StatusCode::kInvalidArgument, bad.reason);
    OS_EXPECT_ERROR(store.Stat(bad.key), absl::StatusCode::kInvalidArgument, bad.reason);
    OS_EXPECT_ERROR(store.Delete(bad.key), absl::StatusCode::kInvalidArgument, bad.reason);
  }
  OS_ASSIGN_OR_FAIL(ListResult list, store.List(""));
  EXPECT_TRUE(list.objects.empty());
}

void ValidKeysAccepted(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  // 1024 bytes exactly, in segments short enough for any filesystem (100 bytes each).
  std::string longest;
  while (longest.size() + 101 <= 1024) longest += std::string(100, 'p') + "/";
  longest += std::string(1024 - longest.size(), 'q');
  ASSERT_EQ(longest.size(), 1024u);
  const std::string keys[] = {"a", "A-Z_a-z.0-9=+", "x/y/z/w", "v1.2/file.tar.gz", "..a",
                              ".hidden", longest};
  for (const std::string& key : keys) {
    SCOPED_TRACE(key.substr(0, 40));
    OS_EXPECT_OK(ValidateKey(key));
    OS_ASSERT_OK(store.Put(key, key));
    OS_ASSIGN_OR_FAIL(std::string data, store.Get(key));
    EXPECT_EQ(data, key);
  }
}

void KeyAndDirectoryOfKeys(ObjectStore& store, const ObjectStoreConformanceOptions& options) {
  OS_ASSERT_OK(store.Put("node", "leaf"));
  OS_ASSERT_OK(store.Put("other/child", "c"));
  if (options.key_can_be_directory) {
    OS_EXPECT_OK(store.Put("node/child", "below"));
    OS_EXPECT_OK(store.Put("other", "above"));
    OS_ASSIGN_OR_FAIL(std::string above, store.Get("other"));
    EXPECT_EQ(above, "above");
  } else {
    OS_EXPECT_ERROR(store.Put("node/child", "below"), absl::StatusCode::kFailedPrecondition,
                    "node/child");
    OS_EXPECT_ERROR(store.Put("other", "above"), absl::StatusCode::kFailedPrecondition,
                    "other");
  }
  OS_ASSIGN_OR_FAIL(std::string leaf, store.Get("node"));
  EXPECT_EQ(leaf, "leaf");
  OS_ASSIGN_OR_FAIL(std::string child, store.Get("other/child"));
  EXPECT_EQ(child, "c");
}

}  // namespace

std::vector<Case> BasicCases() {
  return {
      {"PutGetEmpty", PutGetEmpty},
      {"PutGetSmall", PutGetSmall},
      {"PutGetMultiAppend5MiB", PutGetMultiAppend5MiB},
      {"StatReportsSizeSha256AndTime", StatReportsSizeSha256AndTime},
      {"GenerationIncreasesOnEveryWrite", GenerationIncreasesOnEveryWrite},
      {"OverwriteReplacesWholeObject", OverwriteReplacesWholeObject},
      {"IfGenerationMatchZeroMeansAbsent", IfGenerationMatchZeroMeansAbsent},
      {"IfGenerationMatchMismatch", IfGenerationMatchMismatch},
      {"ConditionalDelete", ConditionalDelete},
      {"UncommittedWriterLeavesNothing", UncommittedWriterLeavesNothing},
      {"WriterUnusableAfterCommit", WriterUnusableAfterCommit},
      {"RangeReads", RangeReads},
      {"StreamingReadInSmallChunks", StreamingReadInSmallChunks},
      {"ReaderSeesOneGeneration", ReaderSeesOneGeneration},
      {"NotFoundCodes", NotFoundCodes},
      {"InvalidKeysRejected", InvalidKeysRejected},
      {"ValidKeysAccepted", ValidKeysAccepted},
      {"KeyAndDirectoryOfKeys", KeyAndDirectoryOfKeys},
  };
}

namespace {

class ConformanceTest : public ::testing::Test {
 public:
  ConformanceTest(std::shared_ptr<const ObjectStoreConformanceOptions> options, Case c)
      : options_(std::move(options)), case_(c) {}

  void SetUp() override {
    ASSERT_TRUE(options_->factory) << "ObjectStoreConformanceOptions.factory is not set";
    store_ = options_->factory();
    ASSERT_NE(store_, nullptr) << "factory returned no store";
  }
  void TearDown() override { store_.reset(); }
  void TestBody() override { case_.body(*store_, *options_); }

 private:
  std::shared_ptr<const ObjectStoreConformanceOptions> options_;
  Case case_;
  std::unique_ptr<ObjectStore> store_;
};

}  // namespace
}  // namespace objstore_conformance

void RegisterObjectStoreConformanceTests(const std::string& suite_name,
                                         ObjectStoreConformanceOptions options) {
  using objstore_conformance::Case;
  auto shared = std::make_shared<const ObjectStoreConformanceOptions>(std::move(options));
  std::vector<Case> cases = objstore_conformance::BasicCases();
  for (auto more : {objstore_conformance::ListDeleteCases(),
                    objstore_conformance::ConcurrencyCases()}) {
    cases.insert(cases.end(), more.begin(), more.end());
  }
  for (const Case& c : cases) {
    ::testing::RegisterTest(suite_name.c_str(), c.name, nullptr, nullptr, __FILE__, __LINE__,
                            [shared, c]() -> ::testing::Test* {
                              return new objstore_conformance::ConformanceTest(shared, c);
                            });
  }
}

}  // namespace avatar

// The S3 object store against real servers this test starts on loopback: s3rver for the
// bytes, PostgreSQL for the catalog. The shared conformance suite, then what only a shared
// store has: two stores (hosts) on one bucket and catalog, retention of replaced bytes,
// large writers (multipart uploads), and unreachable servers.
#include "common/objstore/s3_object_store.h"

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/objstore/memory_object_store.h"
#include "common/objstore/object_store_conformance.h"
#include "common/postgres/postgres_test_server.h"
#include "common/s3/s3_test_server.h"
#include "common/testing/shared_test_server.h"
#include "common/util/sha256.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace avatar {
namespace {

using ::testing::HasSubstr;

struct Servers {
  s3::S3TestServer* s3;
  PostgresTestServer* pg;
};

// Both servers, started on first use and stopped at exit; null (and a failure) if either
// cannot start.
Servers* Shared() {
  static Servers servers{
      SharedTestServer<s3::S3TestServer>(
          "s3rver", [] { return s3::S3TestServer::Start(AVATAR_SOURCE_DIR); }),
      SharedTestServer<PostgresTestServer>("the test PostgreSQL server",
                                           [] { return PostgresTestServer::Start(); })};
  return servers.s3 != nullptr && servers.pg != nullptr ? &servers : nullptr;
}

// Options for a store of its own (a fresh catalog schema and blob prefix), or for `name`'s.
S3ObjectStoreOptions OptionsFor(const std::string& name) {
  S3ObjectStoreOptions o;
  o.s3 = Shared()->s3->ClientOptions("avatar-test");
  o.create_bucket = true;
  o.blob_prefix = name + "/";
  o.catalog_conninfo = Shared()->pg->conninfo();
  o.catalog_schema = name;
  return o;
}

std::string NewName() {
  static std::atomic<int> next{0};
  return absl::StrCat("s", next++);
}

std::unique_ptr<ObjectStore> Open(const S3ObjectStoreOptions& o) {
  auto store = OpenS3ObjectStore(o);
  EXPECT_TRUE(store.ok()) << store.status();
  return store.ok() ? std::move(store).value() : nullptr;
}

const bool kRegistered = [] {
  RegisterObjectStoreConformanceTests("S3ObjectStore", {[]() -> std::unique_ptr<ObjectStore> {
                                        if (Shared() == nullptr) return nullptr;
                                        return Open(OptionsFor(NewName()));
                                      }});
  return true;
}();

std::string Pattern(size_t n, int seed) {
  std::string s(n, '\0');
  for (size_t i = 0; i < n; ++i) s[i] = static_cast<char>((i * 131 + seed * 7) % 251);
  return s;
}

TEST(S3ObjectStoreTest, TwoHostsShareObjectsAndGenerations) {
  ASSERT_NE(Shared(), nullptr);
  const S3ObjectStoreOptions o = OptionsFor(NewName());
  std::unique_ptr<ObjectStore> a = Open(o), b = Open(o);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  absl::StatusOr<ObjectInfo> put = a->Put("jobs/j1/model.pt", "weights");
  ASSERT_TRUE(put.ok()) << put.status();
  absl::StatusOr<std::string> got = b->Get("jobs/j1/model.pt");
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(*got, "weights");
  // Racing conditional creates from both hosts: exactly one wins.
  std::atomic<int> wins{0}, lost{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 6; ++t) {
    threads.emplace_back([&, t] {
      WriteOptions create_only;
      create_only.if_generation_match = 0;
      absl::StatusOr<ObjectInfo> r =
          (t % 2 ? *a : *b).Put("lock", absl::StrCat("writer ", t), create_only);
      if (r.ok()) ++wins;
      if (absl::IsFailedPrecondition(r.status())) ++lost;
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(wins.load(), 1);
  EXPECT_EQ(lost.load(), 5);
}

TEST(S3ObjectStoreTest, ReplacedBytesAreRetiredAfterRetention) {
  ASSERT_NE(Shared(), nullptr);
  S3ObjectStoreOptions o = OptionsFor(NewName());
  o.retain_replaced_s = 0;  // retire at once: a reader past its first window loses its bytes
  std::unique_ptr<ObjectStore> store = Open(o);
  ASSERT_NE(store, nullptr);
  const std::string v1 = Pattern(3 << 20, 1);
  ASSERT_TRUE(store->Put("big", v1).ok());
  absl::StatusOr<std::unique_ptr<ObjectReader>> reader = store->NewReader("big");
  ASSERT_TRUE(reader.ok());
  std::string chunk;
  ASSERT_TRUE((*reader)->Read(1000, &chunk).ok());
  EXPECT_EQ(chunk, v1.substr(0, 1000));
  ASSERT_TRUE(store->Put("big", "v2").ok());  // retires v1's blob, deleted by this commit's pass
  absl::Status s;
  while (s.ok()) {
    s = (*reader)->Read(1 << 20, &chunk);
    if (s.ok() && chunk.empty()) break;
  }
  EXPECT_EQ(s.code(), absl::StatusCode::kAborted) << s;
  EXPECT_THAT(s.message(), HasSubstr("retired"));
  absl::StatusOr<std::string> now = store->Get("big");
  ASSERT_TRUE(now.ok());
  EXPECT_EQ(*now, "v2");
}

// Blobs in the bucket under the store's blob prefix.
std::vector<std::string> BlobsUnder(s3::S3Client& client, const std::string& prefix) {
  std::vector<std::string> keys;
  std::string token;
  do {
    absl::StatusOr<s3::ListPage> page = client.List(prefix + "blobs/", token);
    EXPECT_TRUE(page.ok()) << page.status();
    if (!page.ok()) break;
    for (const s3::ListedObject& o : page->objects) keys.push_back(o.key);
    token = page->next_token;
  } while (!token.empty());
  return keys;
}

// Orphans (blobs no catalog row names: an upload whose publish never happened) are deleted
// once old enough; current blobs, replaced blobs still retained for open readers, young
// orphans and everything outside the store's blob prefix stay.
TEST(S3ObjectStoreTest, OrphanSweepDeletesOnlyOldUnreferencedBlobs) {
  ASSERT_NE(Shared(), nullptr);
  const std::string name = NewName();
  const S3ObjectStoreOptions o = OptionsFor(name);
  std::unique_ptr<ObjectStore> store = Open(o);
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::unique_ptr<s3::S3Client>> client = s3::S3Client::Create(o.s3);
  ASSERT_TRUE(client.ok()) << client.status();
  ASSERT_TRUE(store->Put("a", "first a").ok());
  absl::StatusOr<std::unique_ptr<ObjectReader>> old_reader = store->NewReader("a");
  ASSERT_TRUE(old_reader.ok());
  ASSERT_TRUE(store->Put("a", "second a").ok());  // the first blob is retired, kept 600 s
  ASSERT_TRUE(store->Put("b", "b").ok());
  const std::vector<std::string> live = BlobsUnder(**client, o.blob_prefix);
  ASSERT_EQ(live.size(), 3u);
  const std::vector<std::string> strays = {o.blob_prefix + "blobs/b0000000000000000orphan1",
                                           o.blob_prefix + "blobs/zzzzzzzzzzzzzzzzorphan2",
                                           o.blob_prefix + "blobs/m1234orphan3"};
  for (const std::string& k : strays) ASSERT_TRUE((*client)->Put(k, "lost", Sha256Hex("lost")).ok());
  const std::string outside = o.blob_prefix + "other/x", other_store = "elsewhere/blobs/y";
  ASSERT_TRUE((*client)->Put(outside, "x", Sha256Hex("x")).ok());
  ASSERT_TRUE((*client)->Put(other_store, "y", Sha256Hex("y")).ok());

  OrphanSweepOptions sweep;  // default age: everything here is too young
  absl::StatusOr<OrphanSweepStats> young = SweepOrphanBlobs(*store, sweep);
  ASSERT_TRUE(young.ok()) << young.status();
  EXPECT_EQ(young->blobs, 6);
  EXPECT_EQ(young->referenced, 3);
  EXPECT_EQ(young->young, 3);
  EXPECT_EQ(young->deleted, 0);

  sweep.min_age_s = 0;
  sweep.page_size = 2;  // the merge across listing pages
  absl::StatusOr<OrphanSweepStats> swept = SweepOrphanBlobs(*store, sweep);
  ASSERT_TRUE(swept.ok()) << swept.status();
  EXPECT_EQ(swept->blobs, 6);
  EXPECT_EQ(swept->referenced, 3);
  EXPECT_EQ(swept->deleted, 3);
  EXPECT_EQ(swept->deleted_bytes, 12);
  EXPECT_EQ(swept->failed, 0);
  std::vector<std::string> left = BlobsUnder(**client, o.blob_prefix);
  std::vector<std::string> expected = live;
  std::sort(left.begin(), left.end());
  std::sort(expected.begin(), expected.end());
  EXPECT_EQ(left, expected);
  EXPECT_EQ(*store->Get("a"), "second a");
  EXPECT_EQ(*store->Get("b"), "b");
  std::string chunk;
  ASSERT_TRUE((*old_reader)->Read(100, &chunk).ok());  // its retained blob is still there
  EXPECT_EQ(chunk, "first a");
  EXPECT_TRUE((*client)->Get(outside).ok());
  EXPECT_TRUE((*client)->Get(other_store).ok());

  // At most max_deletes orphans per pass: two strays, two passes.
  for (const std::string& k : {strays[0], strays[1]}) {
    ASSERT_TRUE((*client)->Put(k, "lost", Sha256Hex("lost")).ok());
  }
  sweep.max_deletes = 1;
  absl::StatusOr<OrphanSweepStats> first = SweepOrphanBlobs(*store, sweep);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(first->deleted, 1);
  EXPECT_LT(first->blobs, 5);  // it stopped listing once it had one
  sweep.max_deletes = 100;
  absl::StatusOr<OrphanSweepStats> again = SweepOrphanBlobs(*store, sweep);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->deleted, 1);
  EXPECT_EQ(again->referenced, 3);
  again = SweepOrphanBlobs(*store, sweep);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->deleted, 0);
  EXPECT_EQ(again->referenced, 3);
}

// A store on the wrong catalog (a schema that names none of the prefix's blobs) would take
// every blob for an orphan: the guard refuses and deletes nothing.
TEST(S3ObjectStoreTest, OrphanSweepRefusesWhenTheCatalogNamesTooFewBlobs) {
  ASSERT_NE(Shared(), nullptr);
  const S3ObjectStoreOptions o = OptionsFor(NewName());
  std::unique_ptr<ObjectStore> store = Open(o);
  ASSERT_NE(store, nullptr);
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(store->Put(absl::StrCat("k", i), "v").ok());
  S3ObjectStoreOptions wrong = o;
  wrong.catalog_schema = o.catalog_schema + "_empty";
  std::unique_ptr<ObjectStore> misconfigured = Open(wrong);
  ASSERT_NE(misconfigured, nullptr);
  OrphanSweepOptions sweep;
  sweep.min_age_s = 0;
  sweep.guard_min_orphans = 2;
  absl::StatusOr<OrphanSweepStats> refused = SweepOrphanBlobs(*misconfigured, sweep);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition) << refused.status();
  EXPECT_THAT(refused.status().message(), HasSubstr("Nothing was deleted"));
  for (int i = 0; i < 4; ++i) EXPECT_EQ(*store->Get(absl::StrCat("k", i)), "v");

  CancelToken cancel;
  cancel.Cancel();
  sweep.cancel = &cancel;
  EXPECT_EQ(SweepOrphanBlobs(*store, sweep).status().code(), absl::StatusCode::kCancelled);
  sweep.cancel = nullptr;
  sweep.page_size = 0;
  EXPECT_EQ(SweepOrphanBlobs(*store, sweep).status().code(), absl::StatusCode::kInvalidArgument);
  std::unique_ptr<ObjectStore> memory = NewMemoryObjectStore();
  EXPECT_EQ(SweepOrphanBlobs(*memory).status().code(), absl::StatusCode::kInvalidArgument);
}

// With orphan_sweep_interval_s the store sweeps by itself and reports each pass.
TEST(S3ObjectStoreTest, BackgroundSweepReportsEachPass) {
  ASSERT_NE(Shared(), nullptr);
  S3ObjectStoreOptions o = OptionsFor(NewName());
  std::unique_ptr<ObjectStore> plain = Open(o);
  ASSERT_NE(plain, nullptr);
  ASSERT_TRUE(plain->Put("kept", "v").ok());
  absl::StatusOr<std::unique_ptr<s3::S3Client>> client = s3::S3Client::Create(o.s3);
  ASSERT_TRUE(client.ok());
  ASSERT_TRUE((*client)->Put(o.blob_prefix + "blobs/orphan", "lost", Sha256Hex("lost")).ok());
  o.orphan_sweep_interval_s = 0.2;
  o.orphan_min_age_s = 0;
  absl::Mutex mu;
  std::vector<absl::StatusOr<OrphanSweepStats>> passes;
  o.on_orphan_sweep = [&](const absl::StatusOr<OrphanSweepStats>& r) {
    absl::MutexLock lock(&mu);
    passes.push_back(r);
  };
  std::unique_ptr<ObjectStore> sweeping = Open(o);
  ASSERT_NE(sweeping, nullptr);
  {
    absl::MutexLock lock(&mu);
    ASSERT_TRUE(mu.AwaitWithTimeout(absl::Condition(
                                        +[](std::vector<absl::StatusOr<OrphanSweepStats>>* p) {
                                          return p->size() >= 2;
                                        },
                                        &passes),
                                    absl::Seconds(20)));
    ASSERT_TRUE(passes[0].ok()) << passes[0].status();
    EXPECT_EQ(passes[0]->deleted, 1);
    ASSERT_TRUE(passes[1].ok()) << passes[1].status();
    EXPECT_EQ(passes[1]->deleted, 0);
    EXPECT_EQ(passes[1]->referenced, 1);
  }
  sweeping.reset();  // stops and joins the sweeper
  EXPECT_EQ(*plain->Get("kept"), "v");
}

// Parts s3rver holds for multipart uploads not yet completed, in every bucket (its files
// ._S3rver_uploads/<upload id>/<part number>).
int StoredParts() {
  int n = 0;
  std::error_code ec;
  for (auto it = std::filesystem::recursive_directory_iterator(Shared()->s3->data_dir(), ec);
       !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec)) {
    const std::filesystem::path& p = it->path();
    const std::string name = p.filename().string();  // a part is its number ("1.md5": its digest)
    if (it->is_regular_file() && p.parent_path().parent_path().filename() == "._S3rver_uploads" &&
        !name.empty() && std::all_of(name.begin(), name.end(), ::isdigit)) {
      ++n;
    }
  }
  return n;
}

// Appends `data` in 300,000-byte pieces (not a divisor of any part size).
void AppendInPieces(ObjectWriter& w, const std::string& data) {
  for (size_t i = 0; i < data.size(); i += 300000) {
    ASSERT_TRUE(w.Append(absl::string_view(data).substr(i, 300000)).ok());
  }
}

// A store of its own whose writers send parts of S3's smallest size.
std::unique_ptr<ObjectStore> OpenWithSmallestParts() {
  S3ObjectStoreOptions o = OptionsFor(NewName());
  o.part_bytes = s3::kMinPartBytes;
  return Open(o);
}

// An object past part_bytes streams out as a multipart upload while it is written: its full
// parts are on the server before Commit, nothing is visible until then, and the assembled
// object reads back across the part boundaries with the digest of all its bytes. One of
// exactly part_bytes is a single PUT.
TEST(S3ObjectStoreTest, LargeWritesStreamAsMultipartUploads) {
  ASSERT_NE(Shared(), nullptr);
  std::unique_ptr<ObjectStore> store = OpenWithSmallestParts();
  ASSERT_NE(store, nullptr);
  const size_t part = s3::kMinPartBytes;
  const std::string data = Pattern(2 * part + 777, 2);
  const int parts_before = StoredParts();
  auto writer = store->NewWriter("videos/v/source");
  ASSERT_TRUE(writer.ok());
  AppendInPieces(**writer, data);
  EXPECT_EQ(StoredParts(), parts_before + 2);  // the last 777 bytes wait for Commit
  EXPECT_EQ(store->Stat("videos/v/source").status().code(), absl::StatusCode::kNotFound);
  absl::StatusOr<ObjectInfo> info = (*writer)->Commit();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(StoredParts(), parts_before);  // assembled
  EXPECT_EQ(info->size, static_cast<int64_t>(data.size()));
  EXPECT_EQ(info->sha256, Sha256Hex(data));
  absl::StatusOr<std::string> all = store->Get("videos/v/source");
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_TRUE(*all == data);
  const int64_t at = static_cast<int64_t>(part) - 100, length = static_cast<int64_t>(part) + 200;
  absl::StatusOr<std::string> seam = store->Get("videos/v/source", {at, length});
  ASSERT_TRUE(seam.ok()) << seam.status();
  EXPECT_TRUE(*seam == data.substr(part - 100, part + 200));

  const std::string one_part = Pattern(part, 3);
  auto exact = store->NewWriter("videos/v/exact");
  ASSERT_TRUE(exact.ok());
  AppendInPieces(**exact, one_part);
  EXPECT_EQ(StoredParts(), parts_before);
  absl::StatusOr<ObjectInfo> exact_info = (*exact)->Commit();
  ASSERT_TRUE(exact_info.ok()) << exact_info.status();
  EXPECT_EQ(exact_info->sha256, Sha256Hex(one_part));
  EXPECT_TRUE(*store->Get("videos/v/exact") == one_part);
}

// A large writer dropped before Commit publishes nothing and leaves no blob in the listing
// the orphan sweep reads (it aborts its upload; s3rver 3.7 has no AbortMultipartUpload, so
// the parts themselves are not seen to go here).
TEST(S3ObjectStoreTest, ADroppedLargeWriterPublishesNothing) {
  ASSERT_NE(Shared(), nullptr);
  std::unique_ptr<ObjectStore> store = OpenWithSmallestParts();
  ASSERT_NE(store, nullptr);
  {
    auto writer = store->NewWriter("videos/v/source");
    ASSERT_TRUE(writer.ok());
    AppendInPieces(**writer, Pattern(2 * s3::kMinPartBytes + 1, 4));
  }
  EXPECT_EQ(store->Stat("videos/v/source").status().code(), absl::StatusCode::kNotFound);
  OrphanSweepOptions sweep;
  sweep.min_age_s = 0;
  absl::StatusOr<OrphanSweepStats> stats = SweepOrphanBlobs(*store, sweep);
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_EQ(stats->blobs, 0);
}

TEST(S3ObjectStoreTest, UnreachableServersAreUnavailable) {
  ASSERT_NE(Shared(), nullptr);
  S3ObjectStoreOptions o = OptionsFor(NewName());
  o.catalog_conninfo = "postgresql://avatar@127.0.0.1:1/postgres";
  auto no_catalog = OpenS3ObjectStore(o);
  EXPECT_EQ(no_catalog.status().code(), absl::StatusCode::kUnavailable) << no_catalog.status();
  EXPECT_THAT(no_catalog.status().message(), HasSubstr("object catalog"));

  o = OptionsFor(NewName());
  o.s3.endpoint = "http://127.0.0.1:1";
  o.s3.connect_timeout_s = 2;
  o.create_bucket = false;
  std::unique_ptr<ObjectStore> store = Open(o);  // the catalog is fine
  ASSERT_NE(store, nullptr);
  absl::StatusOr<ObjectInfo> put = store->Put("k", "v");
  EXPECT_EQ(put.status().code(), absl::StatusCode::kUnavailable) << put.status();
  EXPECT_EQ(store->Stat("k").status().code(), absl::StatusCode::kNotFound);  // nothing published
}

TEST(S3ObjectStoreTest, OptionsAreChecked) {
  S3ObjectStoreOptions o;
  o.s3.endpoint = "http://127.0.0.1:9000";
  o.s3.bucket = "bucket";
  EXPECT_THAT(o.Validate().message(), HasSubstr("catalog_conninfo"));
  o.catalog_conninfo = "host=db";
  EXPECT_TRUE(o.Validate().ok());
  o.blob_prefix = "no-slash";
  EXPECT_THAT(o.Validate().message(), HasSubstr("must end in '/'"));
  o.blob_prefix = "../x/";
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  o.blob_prefix = "";
  o.part_bytes = s3::kMinPartBytes - 1;  // S3 refuses parts this small
  EXPECT_THAT(o.Validate().message(), HasSubstr("part_bytes"));
  o.part_bytes = s3::kMaxPartBytes + 1;
  EXPECT_THAT(o.Validate().message(), HasSubstr("part_bytes"));
  o.part_bytes = s3::kMaxPartBytes;
  EXPECT_TRUE(o.Validate().ok());
}

}  // namespace
}  // namespace avatar

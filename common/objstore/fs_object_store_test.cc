// Filesystem-backend specifics: the documented on-disk layout, crash repair, temp-file
// cleanup, reopening, the root lock and filesystem key limits.
#include "common/objstore/fs_object_store.h"

#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/testing/test_dirs.h"
#include "common/util/sha256.h"
#include "gtest/gtest.h"

namespace avatar {
namespace {

namespace fs = std::filesystem;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void WriteFile(const std::string& path, const std::string& data) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << data;
}

uint64_t InodeOf(const std::string& path) {
  struct stat st;
  EXPECT_EQ(::stat(path.c_str(), &st), 0) << path;
  return st.st_ino;
}

class FsObjectStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = NewTestDir("fs");
    Open();
  }
  void Open() {
    store_.reset();  // release the root lock before reopening
    FsObjectStoreOptions options;
    options.root = root_;
    auto store = NewFsObjectStore(options);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = std::move(store).value();
  }

  std::string root_;
  std::unique_ptr<ObjectStore> store_;
};

TEST_F(FsObjectStoreTest, LayoutOnDiskIsAsDocumented) {
  auto info = store_->Put("datasets/x/frames.bin", "frame bytes");
  ASSERT_TRUE(info.ok()) << info.status();
  const std::string data_path = root_ + "/objects/datasets/x/frames.bin";
  const std::string meta_path = root_ + "/meta/datasets/x/frames.bin";
  EXPECT_TRUE(fs::is_regular_file(data_path));
  EXPECT_EQ(ReadFile(data_path), "frame bytes");
  EXPECT_EQ(ReadFile(meta_path),
            absl::StrCat("avatar-object-meta v1\nsize 11\nsha256 ", Sha256Hex("frame bytes"),
                         "\ngeneration ", info->generation,
                         "\nupdated_us ", absl::ToUnixMicros(info->updated),
                         "\ninode ", InodeOf(data_path), "\n"));
  EXPECT_TRUE(fs::exists(root_ + "/LOCK"));
  EXPECT_TRUE(fs::is_empty(root_ + "/tmp")) << "committed writers leave no temp files";
  // An uncommitted writer streams into tmp/ and cleans up after itself.
  {
    auto writer = store_->NewWriter("pending");
    ASSERT_TRUE(writer.ok());
    ASSERT_TRUE((*writer)->Append("abc").ok());
    EXPECT_FALSE(fs::is_empty(root_ + "/tmp"));
  }
  EXPECT_TRUE(fs::is_empty(root_ + "/tmp"));
}

TEST_F(FsObjectStoreTest, CrashBetweenRenamesIsRepairedOnStat) {
  auto v1 = store_->Put("crash/key", "version one");
  ASSERT_TRUE(v1.ok()) << v1.status();
  // Simulate a crash after "rename data into place" but before "rename meta into place":
  // a new data file (new inode) under the old sidecar.
  const std::string data_path = root_ + "/objects/crash/key";
  const std::string staged = root_ + "/staged";
  WriteFile(staged, "version two, longer");
  fs::rename(staged, data_path);
  auto stat = store_->Stat("crash/key");
  ASSERT_TRUE(stat.ok()) << stat.status();
  EXPECT_EQ(stat->size, 19);
  EXPECT_EQ(stat->sha256, Sha256Hex("version two, longer"));
  EXPECT_GT(stat->generation, v1->generation);
  EXPECT_NE(ReadFile(root_ + "/meta/crash/key").find(absl::StrCat("inode ", InodeOf(data_path))),
            std::string::npos);
  auto again = store_->Stat("crash/key");  // repaired once, stable afterwards
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->generation, stat->generation);
  auto data = store_->Get("crash/key");
  ASSERT_TRUE(data.ok());
  EXPECT_EQ(*data, "version two, longer");
}

TEST_F(FsObjectStoreTest, SameSizeReplacementIsRepairedToo) {
  ASSERT_TRUE(store_->Put("same", "aaaa").ok());
  WriteFile(root_ + "/staged", "bbbb");
  fs::rename(root_ + "/staged", root_ + "/objects/same");
  auto data = store_->Get("same");  // the reader path repairs as well
  ASSERT_TRUE(data.ok()) << data.status();
  EXPECT_EQ(*data, "bbbb");
  auto stat = store_->Stat("same");
  ASSERT_TRUE(stat.ok());
  EXPECT_EQ(stat->sha256, Sha256Hex("bbbb"));
}

TEST_F(FsObjectStoreTest, DataWithoutMetaIsRepairedAndListed) {
  // A crash of the very first commit of a key: data renamed, no sidecar at all.
  fs::create_directories(root_ + "/objects/fresh");
  WriteFile(root_ + "/objects/fresh/obj", "orphan data");
  auto list = store_->List("fresh/");
  ASSERT_TRUE(list.ok()) << list.status();
  ASSERT_EQ(list->objects.size(), 1u);
  EXPECT_EQ(list->objects[0].key, "fresh/obj");
  EXPECT_EQ(list->objects[0].sha256, Sha256Hex("orphan data"));
  EXPECT_GT(list->objects[0].generation, 0);
  EXPECT_TRUE(fs::is_regular_file(root_ + "/meta/fresh/obj"));
}

TEST_F(FsObjectStoreTest, CorruptMetaIsRepaired) {
  auto v1 = store_->Put("corrupt", "payload");
  ASSERT_TRUE(v1.ok());
  WriteFile(root_ + "/meta/corrupt", "garbage\n");
  auto stat = store_->Stat("corrupt");
  ASSERT_TRUE(stat.ok()) << stat.status();
  EXPECT_EQ(stat->sha256, Sha256Hex("payload"));
  EXPECT_EQ(stat->size, 7);
  EXPECT_GT(stat->generation, 0);
}

TEST_F(FsObjectStoreTest, StaleTempFilesRemovedOnReopen) {
  store_.reset();
  WriteFile(root_ + "/tmp/w_0123456789abcdef.data", "half-written upload");
  WriteFile(root_ + "/tmp/w_0123456789abcdef.meta", "half-written meta");
  Open();
  EXPECT_TRUE(fs::is_empty(root_ + "/tmp"));
  auto list = store_->List("");
  ASSERT_TRUE(list.ok());
  EXPECT_TRUE(list->objects.empty());
}

TEST_F(FsObjectStoreTest, ReopenSeesEarlierObjects) {
  std::vector<ObjectInfo> written;
  for (const char* key : {"r/a", "r/b/c", "s"}) {
    auto info = store_->Put(key, absl::StrCat("body of ", key));
    ASSERT_TRUE(info.ok());
    written.push_back(*info);
  }
  Open();
  auto list = store_->List("");
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->objects.size(), written.size());
  for (size_t i = 0; i < written.size(); ++i) {
    EXPECT_EQ(list->objects[i].key, written[i].key);
    EXPECT_EQ(list->objects[i].generation, written[i].generation);
    EXPECT_EQ(list->objects[i].sha256, written[i].sha256);
    auto data = store_->Get(written[i].key);
    ASSERT_TRUE(data.ok());
    EXPECT_EQ(*data, absl::StrCat("body of ", written[i].key));
  }
  // New writes after reopening keep generations increasing.
  auto next = store_->Put("s", "rewritten");
  ASSERT_TRUE(next.ok());
  EXPECT_GT(next->generation, written[2].generation);
}

TEST_F(FsObjectStoreTest, SecondOpenOfSameRootFails) {
  FsObjectStoreOptions options;
  options.root = root_ + "/";  // same directory spelled differently
  auto second = NewFsObjectStore(options);
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(std::string(second.status().message()).find("already open"), std::string::npos)
      << second.status();
}

TEST_F(FsObjectStoreTest, DeletePrunesEmptyDirectories) {
  ASSERT_TRUE(store_->Put("p/q/r/s", "deep").ok());
  ASSERT_TRUE(store_->Put("p/keep", "x").ok());
  ASSERT_TRUE(store_->Delete("p/q/r/s").ok());
  EXPECT_FALSE(fs::exists(root_ + "/objects/p/q"));
  EXPECT_FALSE(fs::exists(root_ + "/meta/p/q"));
  EXPECT_TRUE(fs::exists(root_ + "/objects/p/keep"));
  ASSERT_TRUE(store_->Delete("p/keep").ok());
  EXPECT_FALSE(fs::exists(root_ + "/objects/p"));
  EXPECT_TRUE(fs::is_directory(root_ + "/objects"));
}

TEST_F(FsObjectStoreTest, StaleEmptyDirectoryDoesNotBlockKey) {
  // Left by a crash during pruning: an empty directory where a key now goes.
  fs::create_directories(root_ + "/objects/leaf");
  fs::create_directories(root_ + "/meta/leaf");
  ASSERT_TRUE(store_->Put("leaf", "content").ok());
  auto data = store_->Get("leaf");
  ASSERT_TRUE(data.ok()) << data.status();
  EXPECT_EQ(*data, "content");
}

TEST_F(FsObjectStoreTest, SegmentLongerThanFilenameLimitIsInvalid) {
  const std::string key = "dir/" + std::string(256, 'n');
  auto put = store_->Put(key, "x");
  EXPECT_EQ(put.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(put.status().message()).find("at most 255"), std::string::npos)
      << put.status();
  EXPECT_EQ(store_->Stat(key).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(store_->Put("dir/" + std::string(255, 'n'), "x").ok());
}

TEST(FsObjectStoreOptionsTest, ValidateRejectsEmptyRoot) {
  FsObjectStoreOptions options;
  EXPECT_EQ(options.Validate().code(), absl::StatusCode::kInvalidArgument);
  auto store = NewFsObjectStore(options);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(store.status().message()).find("root"), std::string::npos);
}

TEST(FsObjectStoreOptionsTest, NoFsyncStoreRoundTrips) {
  FsObjectStoreOptions options;
  options.root = NewTestDir("nofsync");
  options.fsync = false;
  auto store = NewFsObjectStore(options);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->Put("k", "v").ok());
  auto data = (*store)->Get("k");
  ASSERT_TRUE(data.ok());
  EXPECT_EQ(*data, "v");
}

}  // namespace
}  // namespace avatar

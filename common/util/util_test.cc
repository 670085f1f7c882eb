#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <vector>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "common/util/allocator.h"
#include "common/util/ids.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

TEST(AllocatorTest, ValidatesThresholds) {
  AllocatorOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.trim_threshold_bytes = -1;
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  o.trim_threshold_bytes = 0;  // glibc defaults: the mmap threshold is not looked at
  o.mmap_threshold_bytes = -5;
  EXPECT_TRUE(o.Validate().ok());
  o = AllocatorOptions();
  o.mmap_threshold_bytes = int64_t{64} << 20;  // above glibc's 32 MiB cap
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  o.mmap_threshold_bytes = int64_t{16} << 20;
  o.trim_threshold_bytes = int64_t{8} << 20;  // mmap threshold above the trim threshold
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ConfigureAllocator(o).code(), absl::StatusCode::kInvalidArgument);
}

#if defined(__GLIBC__)
// With the thresholds set, 1 MiB blocks come from the heap and freeing them keeps the pages
// mapped for the next ones (glibc's default would mmap and unmap each block).
TEST(AllocatorTest, FreedMegabyteBlocksStayInTheHeap) {
  ASSERT_TRUE(ConfigureAllocator(AllocatorOptions()).ok());
  const size_t before = mallinfo2().fordblks;
  std::vector<char*> blocks;
  for (int i = 0; i < 16; ++i) {
    char* p = static_cast<char*>(std::malloc(1 << 20));
    ASSERT_NE(p, nullptr);
    std::memset(p, i, 1 << 20);
    blocks.push_back(p);
  }
  const size_t mapped = mallinfo2().hblkhd;  // bytes in mmapped blocks
  volatile char sink = 0;
  for (char* p : blocks) {
    sink = sink + p[12345];
    std::free(p);
  }
  EXPECT_LT(mapped, size_t{1} << 20) << "1 MiB blocks were mmapped one by one";
  EXPECT_GE(mallinfo2().fordblks, before + (size_t{15} << 20)) << "freed heap was trimmed";
}
#endif

TEST(Sha256Test, KnownVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  Sha256 h;
  h.Update("a");
  h.Update("bc");
  EXPECT_EQ(h.HexDigest(), Sha256Hex("abc"));
}

TEST(IdsTest, ShapeAndUniqueness) {
  std::string a = NewId("job"), b = NewId("job");
  EXPECT_NE(a, b);
  EXPECT_TRUE(IsWellFormedId(a, "job"));
  EXPECT_FALSE(IsWellFormedId(a, "vid"));
  EXPECT_FALSE(IsWellFormedId("job_../../etc", "job"));
  EXPECT_FALSE(IsWellFormedId("job_0123456789ABCDEF", "job"));
}

absl::StatusOr<int> Half(int x) {
  if (x % 2) return absl::InvalidArgumentError("odd");
  return x / 2;
}
absl::Status Quarter(int x, int* out) {
  ASSIGN_OR_RETURN(int h, Half(x));
  ASSIGN_OR_RETURN(*out, Half(h));
  return absl::OkStatus();
}

TEST(StatusMacrosTest, PropagatesAndAnnotates) {
  int out = 0;
  EXPECT_TRUE(Quarter(8, &out).ok());
  EXPECT_EQ(out, 2);
  absl::Status s = Quarter(6, &out);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Annotate(s, "quarter").message(), "quarter: odd");
}

}  // namespace
}  // namespace avatar

#include <gtest/gtest.h>

#include "common/util/ids.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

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

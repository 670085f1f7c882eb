// The S3 client against a real S3-compatible server (s3rver, started by this test on
// loopback), which checks every request's SigV4 signature.
#include "common/s3/s3_client.h"

#include <stdlib.h>

#include <fstream>
#include <memory>
#include <random>
#include <string>

#include "common/s3/s3_test_server.h"
#include "common/testing/shared_test_server.h"
#include "common/util/sha256.h"
#include "common/testing/test_dirs.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace avatar::s3 {
namespace {

using ::testing::HasSubstr;

S3TestServer* Server() {
  return SharedTestServer<S3TestServer>("s3rver",
                                        [] { return S3TestServer::Start(AVATAR_SOURCE_DIR); });
}

std::unique_ptr<S3Client> NewClient(const std::string& bucket) {
  auto c = S3Client::Create(Server()->ClientOptions(bucket));
  EXPECT_TRUE(c.ok()) << c.status();
  if (!c.ok()) return nullptr;
  absl::Status created = (*c)->CreateBucket();
  EXPECT_TRUE(created.ok()) << created;
  return std::move(c).value();
}

std::string RandomBytes(size_t n, int seed) {
  std::mt19937 rng(seed);
  std::string s(n, '\0');
  for (char& c : s) c = static_cast<char>(rng());
  return s;
}

TEST(S3ClientTest, PutGetRangesAndDelete) {
  ASSERT_NE(Server(), nullptr);
  std::unique_ptr<S3Client> c = NewClient("roundtrip");
  ASSERT_NE(c, nullptr);
  const std::string data = RandomBytes(1 << 20, 1);
  const std::string key = "tenants/t/a=b+c/file-1.bin";  // characters SigV4 must encode
  ASSERT_TRUE(c->Put(key, data, Sha256Hex(data)).ok());
  absl::StatusOr<std::string> all = c->Get(key);
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(*all, data);
  absl::StatusOr<std::string> mid = c->Get(key, 1000, 50);
  ASSERT_TRUE(mid.ok()) << mid.status();
  EXPECT_EQ(*mid, data.substr(1000, 50));
  absl::StatusOr<std::string> tail = c->Get(key, data.size() - 7);
  ASSERT_TRUE(tail.ok()) << tail.status();
  EXPECT_EQ(*tail, data.substr(data.size() - 7));
  EXPECT_EQ(c->Get(key, data.size() + 10, 5).status().code(), absl::StatusCode::kOutOfRange);

  ASSERT_TRUE(c->Delete(key).ok());
  absl::StatusOr<std::string> gone = c->Get(key);
  EXPECT_EQ(gone.status().code(), absl::StatusCode::kNotFound) << gone.status();
  EXPECT_TRUE(c->Delete(key).ok());  // idempotent
  EXPECT_TRUE(c->CreateBucket().ok());  // already ours
}

TEST(S3ClientTest, PutFileStreamsTheFile) {
  ASSERT_NE(Server(), nullptr);
  std::unique_ptr<S3Client> c = NewClient("files");
  ASSERT_NE(c, nullptr);
  const std::string data = RandomBytes(5 << 20, 2);
  const std::string path = NewTestDir("s3") + "/body";
  std::ofstream(path, std::ios::binary).write(data.data(), data.size());
  ASSERT_TRUE(c->PutFile("big", path, data.size(), Sha256Hex(data)).ok());
  absl::StatusOr<std::string> back = c->Get("big");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(*back == data);
}

TEST(S3ClientTest, UnknownAccessKeyIsPermissionDenied) {
  ASSERT_NE(Server(), nullptr);
  ASSERT_NE(NewClient("secrets"), nullptr);
  S3ClientOptions o = Server()->ClientOptions("secrets");
  o.access_key_id = "NOT-A-KEY";
  auto c = S3Client::Create(o);
  ASSERT_TRUE(c.ok());
  absl::Status s = (*c)->Put("k", "v", Sha256Hex("v"));
  EXPECT_EQ(s.code(), absl::StatusCode::kPermissionDenied) << s;
  EXPECT_THAT(s.message(), HasSubstr("InvalidAccessKeyId"));
}

// s3rver checks the access key but not SigV4 signatures, so the signature is checked against
// AWS's published example (GET /test.txt with a Range header; botocore 1.29 signs it the
// same way).
TEST(S3ClientTest, SignatureMatchesAwsExample) {
  SigV4Request r;
  r.method = "GET";
  r.host = "examplebucket.s3.amazonaws.com";
  r.encoded_path = "/test.txt";
  r.range = "bytes=0-9";
  r.payload_sha256 = Sha256Hex("");
  r.amz_date = "20130524T000000Z";
  r.region = "us-east-1";
  r.access_key_id = "AKIAIOSFODNN7EXAMPLE";
  r.secret_access_key = "wJalrXUtnFEMI/K7MDENG/bPxRfiCYEXAMPLEKEY";
  EXPECT_EQ(SigV4Authorization(r),
            "AWS4-HMAC-SHA256 Credential=AKIAIOSFODNN7EXAMPLE/20130524/us-east-1/s3/"
            "aws4_request, SignedHeaders=host;range;x-amz-content-sha256;x-amz-date, "
            "Signature=f0e8bdb87c964420e857bd35b5d6ed310bd44f0170aba48dd91039c6036bdb41");
}

TEST(S3ClientTest, UnreachableEndpointIsUnavailable) {
  S3ClientOptions o;
  o.endpoint = "http://127.0.0.1:1";
  o.bucket = "any-bucket";
  o.access_key_id = o.secret_access_key = "x";
  o.connect_timeout_s = 2;
  auto c = S3Client::Create(o);
  ASSERT_TRUE(c.ok());
  absl::StatusOr<std::string> r = (*c)->Get("k");
  EXPECT_EQ(r.status().code(), absl::StatusCode::kUnavailable) << r.status();
  EXPECT_THAT(r.status().message(), HasSubstr("127.0.0.1:1"));
}

TEST(S3ClientTest, OptionsAreChecked) {
  S3ClientOptions o;
  o.endpoint = "s3.amazonaws.com";
  o.bucket = "fine-bucket";
  EXPECT_THAT(o.Validate().message(), HasSubstr("http:// or https://"));
  o.endpoint = "https://s3.amazonaws.com";
  o.bucket = "Bad_Bucket";
  EXPECT_THAT(o.Validate().message(), HasSubstr("lowercase"));
  o.bucket = "fine-bucket";
  EXPECT_TRUE(o.Validate().ok());
  ::unsetenv("AWS_ACCESS_KEY_ID");
  ::unsetenv("AWS_SECRET_ACCESS_KEY");
  auto c = S3Client::Create(o);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(c.status().message(), HasSubstr("credentials"));
}

TEST(S3ClientTest, SigningPrimitives) {
  // RFC 4231 test case 2.
  const std::string mac = HmacSha256("Jefe", "what do ya want for nothing?");
  ASSERT_EQ(mac.size(), 32u);
  EXPECT_EQ(static_cast<unsigned char>(mac[0]), 0x5b);
  EXPECT_EQ(static_cast<unsigned char>(mac[31]), 0x43);
  EXPECT_EQ(UriEncodePath("/b/a=b+c d/~x"), "/b/a%3Db%2Bc%20d/~x");
}

}  // namespace
}  // namespace avatar::s3

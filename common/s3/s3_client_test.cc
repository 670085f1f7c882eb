// The S3 client against a real S3-compatible server (s3rver, started by this test on
// loopback), which checks every request's SigV4 signature.
#include "common/s3/s3_client.h"

#include <stdlib.h>

#include <algorithm>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/s3/s3_test_server.h"
#include "common/testing/shared_test_server.h"
#include "common/util/sha256.h"
#include "common/testing/test_dirs.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace avatar::s3 {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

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

// A multipart upload: parts sent out of order are assembled by number, across their
// boundaries, and the object appears only once the upload is completed.
TEST(S3ClientTest, MultipartUploadAssemblesPartsInOrder) {
  ASSERT_NE(Server(), nullptr);
  std::unique_ptr<S3Client> c = NewClient("multipart");
  ASSERT_NE(c, nullptr);
  const size_t part = kMinPartBytes;
  const std::string data = RandomBytes(2 * part + 1234, 3);
  const std::string parts[3] = {data.substr(0, part), data.substr(part, part),
                                data.substr(2 * part)};
  absl::StatusOr<std::string> id = c->CreateMultipartUpload("mp/object");
  ASSERT_TRUE(id.ok()) << id.status();
  EXPECT_FALSE(id->empty());
  std::vector<std::string> etags(3);
  for (int n : {2, 3, 1}) {
    const std::string& body = parts[n - 1];
    absl::StatusOr<std::string> etag = c->UploadPart("mp/object", *id, n, body, Sha256Hex(body));
    ASSERT_TRUE(etag.ok()) << etag.status();
    EXPECT_FALSE(etag->empty());
    etags[n - 1] = *etag;
  }
  EXPECT_EQ(c->Get("mp/object").status().code(), absl::StatusCode::kNotFound);
  ASSERT_TRUE(c->CompleteMultipartUpload("mp/object", *id, etags).ok());
  absl::StatusOr<std::string> back = c->Get("mp/object");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(*back == data);
  absl::StatusOr<std::string> seam = c->Get("mp/object", part - 10, 20);
  ASSERT_TRUE(seam.ok()) << seam.status();
  EXPECT_EQ(*seam, data.substr(part - 10, 20));

  EXPECT_EQ(c->UploadPart("mp/object", *id, 0, "x", Sha256Hex("x")).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(c->UploadPart("mp/object", *id, kMaxMultipartParts + 1, "x", Sha256Hex("x"))
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(c->CompleteMultipartUpload("mp/other", *id, {}).code(),
            absl::StatusCode::kInvalidArgument);
}

// ListObjectsV2 in pages: only the prefix's keys, in order, with sizes and times, across
// continuation tokens; keys with characters XML and SigV4 must escape come back intact.
TEST(S3ClientTest, ListPagesThroughAPrefix) {
  ASSERT_NE(Server(), nullptr);
  std::unique_ptr<S3Client> c = NewClient("listing");
  ASSERT_NE(c, nullptr);
  const absl::Time before = absl::Now() - absl::Seconds(5);
  std::vector<std::string> keys;
  for (int i = 0; i < 5; ++i) keys.push_back(absl::StrCat("p/blobs/k", i));
  keys.push_back("p/blobs/a&b <c>+d=e");
  for (const std::string& k : keys) {
    const std::string data(k.size(), 'x');
    ASSERT_TRUE(c->Put(k, data, Sha256Hex(data)).ok()) << k;
  }
  ASSERT_TRUE(c->Put("p/other", "o", Sha256Hex("o")).ok());
  ASSERT_TRUE(c->Put("q/blobs/k9", "o", Sha256Hex("o")).ok());

  std::vector<ListedObject> all;
  std::string token;
  int pages = 0;
  do {
    absl::StatusOr<ListPage> page = c->List("p/blobs/", token, /*max_keys=*/2);
    ASSERT_TRUE(page.ok()) << page.status();
    EXPECT_LE(page->objects.size(), 2u);
    all.insert(all.end(), page->objects.begin(), page->objects.end());
    token = page->next_token;
    ASSERT_LT(++pages, 10);
  } while (!token.empty());
  EXPECT_EQ(pages, 3);
  std::sort(keys.begin(), keys.end());
  ASSERT_EQ(all.size(), keys.size());
  for (size_t i = 0; i < keys.size(); ++i) {
    EXPECT_EQ(all[i].key, keys[i]);
    EXPECT_EQ(all[i].size, static_cast<int64_t>(keys[i].size()));
    EXPECT_GT(all[i].last_modified, before);
    EXPECT_LT(all[i].last_modified, absl::Now() + absl::Seconds(5));
  }
  absl::StatusOr<ListPage> none = c->List("nothing/");
  ASSERT_TRUE(none.ok()) << none.status();
  EXPECT_TRUE(none->objects.empty());
  EXPECT_TRUE(none->next_token.empty());
  EXPECT_EQ(c->List("p/", "", 0).status().code(), absl::StatusCode::kInvalidArgument);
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
// The date, region and credentials of AWS's SigV4 examples, with an empty body.
SigV4Request AwsExampleRequest() {
  SigV4Request r;
  r.payload_sha256 = Sha256Hex("");
  r.amz_date = "20130524T000000Z";
  r.region = "us-east-1";
  r.access_key_id = "AKIAIOSFODNN7EXAMPLE";
  r.secret_access_key = "wJalrXUtnFEMI/K7MDENG/bPxRfiCYEXAMPLEKEY";
  return r;
}

TEST(S3ClientTest, SignatureMatchesAwsExample) {
  SigV4Request r = AwsExampleRequest();
  r.method = "GET";
  r.host = "examplebucket.s3.amazonaws.com";
  r.encoded_path = "/test.txt";
  r.range = "bytes=0-9";
  EXPECT_EQ(SigV4Authorization(r),
            "AWS4-HMAC-SHA256 Credential=AKIAIOSFODNN7EXAMPLE/20130524/us-east-1/s3/"
            "aws4_request, SignedHeaders=host;range;x-amz-content-sha256;x-amz-date, "
            "Signature=f0e8bdb87c964420e857bd35b5d6ed310bd44f0170aba48dd91039c6036bdb41");
}

// A query string, as ListObjectsV2 sends one: AWS's published example (GET
// /?max-keys=2&prefix=J), and a listing whose values SigV4 must encode and sort (the
// signature botocore 1.29.27 computes for the same request).
TEST(S3ClientTest, QuerySignatureMatchesAwsExample) {
  SigV4Request r = AwsExampleRequest();
  r.method = "GET";
  r.host = "examplebucket.s3.amazonaws.com";
  r.encoded_path = "/";
  r.canonical_query = CanonicalQuery({{"prefix", "J"}, {"max-keys", "2"}});
  EXPECT_EQ(r.canonical_query, "max-keys=2&prefix=J");
  EXPECT_EQ(SigV4Authorization(r),
            "AWS4-HMAC-SHA256 Credential=AKIAIOSFODNN7EXAMPLE/20130524/us-east-1/s3/"
            "aws4_request, SignedHeaders=host;x-amz-content-sha256;x-amz-date, "
            "Signature=34b48302e7b5fa45bde8084f4b7868a86f0a534bc59db6670ed5711ef69dc6f7");

  r.host = "127.0.0.1:4568";
  r.encoded_path = "/bkt";
  r.canonical_query = CanonicalQuery({{"list-type", "2"},
                                      {"prefix", "p/blobs/"},
                                      {"continuation-token", "a+b="},
                                      {"max-keys", "2"}});
  EXPECT_EQ(r.canonical_query,
            "continuation-token=a%2Bb%3D&list-type=2&max-keys=2&prefix=p%2Fblobs%2F");
  EXPECT_EQ(SigV4Authorization(r),
            "AWS4-HMAC-SHA256 Credential=AKIAIOSFODNN7EXAMPLE/20130524/us-east-1/s3/"
            "aws4_request, SignedHeaders=host;x-amz-content-sha256;x-amz-date, "
            "Signature=647d44e3803b925c867a0109594831631e372888457236b8bce043296110010b");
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

// While S3 is unreachable a request is retried with backoff, and succeeds once the server
// is back; with one attempt it fails at once. Its own server, stopped and restarted on the
// same port and data.
TEST(S3ClientTest, RetriesUntilTheServerIsBack) {
  auto server = S3TestServer::Start(AVATAR_SOURCE_DIR);
  ASSERT_TRUE(server.ok()) << server.status();
  S3ClientOptions o = (*server)->ClientOptions("retries");
  o.max_attempts = 10;
  o.retry_base_s = 0.1;
  o.retry_max_s = 1;
  auto c = S3Client::Create(o);
  ASSERT_TRUE(c.ok()) << c.status();
  ASSERT_TRUE((*c)->CreateBucket().ok());
  ASSERT_TRUE((*c)->Put("k", "value", Sha256Hex("value")).ok());
  o.max_attempts = 1;
  auto once = S3Client::Create(o);
  ASSERT_TRUE(once.ok()) << once.status();

  ASSERT_TRUE((*server)->Stop().ok());
  absl::StatusOr<std::string> down = (*once)->Get("k");
  EXPECT_EQ(down.status().code(), absl::StatusCode::kUnavailable) << down.status();
  EXPECT_THAT(down.status().message(), Not(HasSubstr("attempts")));
  absl::Status restarted;
  std::thread restart([&] {
    absl::SleepFor(absl::Milliseconds(300));
    restarted = (*server)->Restart();
  });
  absl::StatusOr<std::string> back = (*c)->Get("k");  // refused until s3rver listens again
  restart.join();
  ASSERT_TRUE(restarted.ok()) << restarted;
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, "value");

  o.max_attempts = 3;
  auto few = S3Client::Create(o);
  ASSERT_TRUE(few.ok()) << few.status();
  ASSERT_TRUE((*server)->Stop().ok());
  absl::Status gave_up = (*few)->Put("k2", "v", Sha256Hex("v"));
  EXPECT_EQ(gave_up.code(), absl::StatusCode::kUnavailable) << gave_up;
  EXPECT_THAT(gave_up.message(), HasSubstr("(3 attempts)"));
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
  o.max_attempts = 0;
  EXPECT_THAT(o.Validate().message(), HasSubstr("max_attempts"));
  o.max_attempts = 2;
  o.retry_max_s = 0.01;  // below retry_base_s
  EXPECT_THAT(o.Validate().message(), HasSubstr("retry_base_s"));
  o.retry_max_s = 5;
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

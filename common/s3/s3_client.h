// A small S3 REST client (libcurl, AWS Signature Version 4, path-style URLs) for the calls
// the object store needs: put an object (in one request, or as a multipart upload), ranged
// get, delete, listing (ListObjectsV2, for the orphan sweep), and bucket creation for tests
// and first deployments. Works against AWS S3 and S3-compatible servers (MinIO, Ceph RGW,
// s3rver in our tests).
#ifndef AVATAR_COMMON_S3_S3_CLIENT_H_
#define AVATAR_COMMON_S3_S3_CLIENT_H_

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"

namespace avatar::s3 {

// S3's multipart limits: parts per upload, and the size of each part (the last may be
// smaller than the minimum).
inline constexpr int kMaxMultipartParts = 10000;
inline constexpr int64_t kMinPartBytes = int64_t{5} << 20;
inline constexpr int64_t kMaxPartBytes = int64_t{5} << 30;

struct S3ClientOptions {
  // Scheme, host and port: "https://s3.eu-west-1.amazonaws.com", "http://minio:9000".
  std::string endpoint;
  std::string region = "us-east-1";
  std::string bucket;
  // Credentials; empty takes $AWS_ACCESS_KEY_ID / $AWS_SECRET_ACCESS_KEY.
  std::string access_key_id;
  std::string secret_access_key;
  int connect_timeout_s = 10;
  // Whole-request bound; large bodies need it generous (2 GiB at 50 MB/s is ~40 s).
  int request_timeout_s = 600;
  // Attempts per request: one that fails as UNAVAILABLE (no connection, a connection cut,
  // HTTP 500/502/503/504/429: S3's "try again") is sent again after an exponential backoff
  // (retry_base_s x 2^k, at most retry_max_s, randomised to 50-100 %). Every request this
  // client sends is safe to repeat: blob keys are never reused, parts are replaced by number,
  // a completion whose reply was lost is recognised (CompleteMultipartUpload), and a repeated
  // CreateMultipartUpload at worst leaves an empty upload for the bucket's lifecycle rule to
  // abort. 1: none.
  int max_attempts = 4;
  double retry_base_s = 0.2;
  double retry_max_s = 5;

  absl::Status Validate() const;
};

// One object of a listing.
struct ListedObject {
  std::string key;
  int64_t size = 0;
  absl::Time last_modified;
};

// One page of a listing: keys in S3's order (UTF-8 binary), and the token of the next page
// ("" after the last).
struct ListPage {
  std::vector<ListedObject> objects;
  std::string next_token;
};

class S3Client {
 public:
  // INVALID_ARGUMENT for bad options or missing credentials.
  static absl::StatusOr<std::unique_ptr<S3Client>> Create(const S3ClientOptions& options);
  ~S3Client();

  // PUT of the bytes; sha256_hex is the body's digest (avatar::Sha256Hex) (signed, so the
  // server rejects a body that arrives changed).
  absl::Status Put(absl::string_view key, absl::string_view data, absl::string_view sha256_hex);

  // Multipart upload, for objects past one PUT's 5 GiB and for bytes sent while they are
  // produced. Create returns the upload's id. UploadPart sends part part_number (1..10,000;
  // on AWS every part but the last must be >= 5 MiB; its body signed like Put) and returns
  // its ETag. Complete assembles parts 1..n in order from their ETags (INTERNAL when the
  // server's answer is not a CompleteMultipartUploadResult: S3 can report a failed assembly
  // in a 200). Abort drops an unfinished upload's stored parts.
  absl::StatusOr<std::string> CreateMultipartUpload(absl::string_view key);
  absl::StatusOr<std::string> UploadPart(absl::string_view key, absl::string_view upload_id,
                                         int part_number, absl::string_view data,
                                         absl::string_view sha256_hex);
  absl::Status CompleteMultipartUpload(absl::string_view key, absl::string_view upload_id,
                                       const std::vector<std::string>& etags);
  absl::Status AbortMultipartUpload(absl::string_view key, absl::string_view upload_id);
  // Bytes [offset, offset + length) (length < 0: to the end). NOT_FOUND if missing.
  absl::StatusOr<std::string> Get(absl::string_view key, int64_t offset = 0,
                                  int64_t length = -1);
  // One page (ListObjectsV2) of the keys that start with prefix: at most max_keys (1..1000),
  // after the page whose next_token is `token` ("" for the first page). INTERNAL if the
  // server's answer cannot be parsed.
  absl::StatusOr<ListPage> List(absl::string_view prefix, absl::string_view token = "",
                                int max_keys = 1000);
  // OK whether or not the object existed (S3's DELETE is idempotent).
  absl::Status Delete(absl::string_view key);
  // Creates the bucket; OK if it exists (S3 says BucketAlreadyExists for another account's
  // bucket too: the first write to it then fails with PERMISSION_DENIED).
  absl::Status CreateBucket();

  const S3ClientOptions& options() const { return options_; }

  struct Call;  // one request (defined in the .cc)

 private:
  struct Handles;
  explicit S3Client(S3ClientOptions options);
  // Signs and sends one request on a pooled handle, again while it is UNAVAILABLE (up to
  // max_attempts); fills *response_body.
  absl::Status Run(const Call& call, std::string* response_body, absl::string_view what,
                   int* attempts = nullptr);
  S3ClientOptions options_;
  std::unique_ptr<Handles> handles_;  // pooled curl handles (connection reuse)
};

// What SigV4 signs for one request (the service is "s3"; headers signed: host, range when
// set, x-amz-content-sha256, x-amz-date).
struct SigV4Request {
  std::string method;
  std::string host;          // as sent in the Host header
  std::string encoded_path;  // UriEncodePath("/bucket/key")
  // The query's name=value pairs, each side UriEncode'd, sorted, joined by '&' ("" for none):
  // CanonicalQuery() makes it.
  std::string canonical_query;
  std::string range;         // Range header value or ""
  std::string payload_sha256;
  std::string amz_date;      // YYYYMMDDTHHMMSSZ
  std::string region;
  std::string access_key_id;
  std::string secret_access_key;
};
// The Authorization header's value.
std::string SigV4Authorization(const SigV4Request& r);
// SigV4's canonical query string (also what the URL carries).
std::string CanonicalQuery(std::vector<std::pair<std::string, std::string>> params);

// SigV4 pieces, exposed for tests: HMAC-SHA256 (raw bytes out), the S3 URI encoding of a
// path (each byte outside A-Za-z0-9-._~ and '/' as %XX).
std::string HmacSha256(absl::string_view key, absl::string_view data);
std::string UriEncodePath(absl::string_view path);

}  // namespace avatar::s3

#endif  // AVATAR_COMMON_S3_S3_CLIENT_H_

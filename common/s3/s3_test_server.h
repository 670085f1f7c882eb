// Test-only: a real S3-compatible server (s3rver, from third_party/s3rver, which
// scripts/fetch_assets installs) on 127.0.0.1 and a free port, storing under a fresh
// directory, stopped and removed when the object is destroyed. It checks SigV4 signatures
// against its fixed credentials (access key and secret "S3RVER").
#ifndef AVATAR_COMMON_S3_S3_TEST_SERVER_H_
#define AVATAR_COMMON_S3_S3_TEST_SERVER_H_

#include <sys/types.h>

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/s3/s3_client.h"

namespace avatar::s3 {

class S3TestServer {
 public:
  // source_dir: the repository root (third_party/s3rver is below it). Waits until the
  // server accepts connections (up to 30 s).
  static absl::StatusOr<std::unique_ptr<S3TestServer>> Start(const std::string& source_dir);
  ~S3TestServer();

  // Client options for `bucket` on this server, with its credentials.
  S3ClientOptions ClientOptions(const std::string& bucket) const;
  std::string endpoint() const;
  // Where s3rver keeps its buckets (for tests that look at what it stored).
  std::string data_dir() const { return root_ + "/data"; }
  // Stops the server (connections are then refused), and starts it again on the same port
  // and data, for tests of what clients do while S3 is unreachable.
  absl::Status Stop();
  absl::Status Restart();

 private:
  S3TestServer() = default;
  absl::Status Launch();
  std::string node_, script_;
  std::string root_;
  int port_ = 0;
  pid_t pid_ = -1;
};

}  // namespace avatar::s3

#endif  // AVATAR_COMMON_S3_S3_TEST_SERVER_H_

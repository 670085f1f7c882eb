#include "common/s3/s3_test_server.h"

#include <signal.h>
#include <stdlib.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"
#include "common/util/subprocess.h"

namespace avatar::s3 {

namespace fs = std::filesystem;

absl::StatusOr<std::unique_ptr<S3TestServer>> S3TestServer::Start(
    const std::string& source_dir) {
  const std::string script = source_dir + "/third_party/s3rver/node_modules/s3rver/bin/s3rver.js";
  if (!fs::exists(script)) {
    return absl::FailedPreconditionError(absl::StrCat(
        script, " is missing; run scripts/setup (scripts/fetch_assets installs s3rver)"));
  }
  std::string node;
  for (const char* dir : {"/usr/bin", "/usr/local/bin"}) {
    if (fs::exists(fs::path(dir) / "node")) {
      node = (fs::path(dir) / "node").string();
      break;
    }
  }
  if (node.empty()) return absl::FailedPreconditionError("node is not installed (scripts/setup)");
  std::unique_ptr<S3TestServer> s(new S3TestServer());
  s->node_ = node;
  s->script_ = script;
  std::string pattern = (fs::temp_directory_path() / "avatar_s3_XXXXXX").string();
  if (::mkdtemp(pattern.data()) == nullptr) return absl::InternalError("mkdtemp failed");
  s->root_ = pattern;
  fs::create_directories(s->root_ + "/data");
  ASSIGN_OR_RETURN(s->port_, FreeLoopbackPort());
  RETURN_IF_ERROR(s->Launch());
  return s;
}

absl::Status S3TestServer::Launch() {
  const std::string log = root_ + "/server.log";
  // s3rver 3.7 encrypts ListObjectsV2 continuation tokens with DES, which OpenSSL 3 offers
  // only through its legacy provider: without it every truncated listing is an HTTP 500.
  ASSIGN_OR_RETURN(pid_, SpawnProcess({node_, "--openssl-legacy-provider", script_,
                                       "--directory", root_ + "/data", "--address",
                                       "127.0.0.1", "--port", absl::StrCat(port_), "--silent"},
                                      "", log));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < deadline) {
    if (LoopbackPortAccepts(port_)) return absl::OkStatus();
    if (!ProcessRunning(pid_)) {
      pid_ = -1;
      return absl::InternalError(absl::StrCat("s3rver exited at start: ", FileTail(log)));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return absl::DeadlineExceededError(
      absl::StrCat("s3rver did not accept connections within 30 s: ", FileTail(log)));
}

absl::Status S3TestServer::Stop() {
  absl::Status s = StopProcess(pid_, SIGTERM, 10);
  pid_ = -1;
  return s;
}

absl::Status S3TestServer::Restart() {
  RETURN_IF_ERROR(Stop());
  return Launch();
}

S3TestServer::~S3TestServer() {
  Stop().IgnoreError();
  std::error_code ignored;
  if (!root_.empty()) fs::remove_all(root_, ignored);
}

std::string S3TestServer::endpoint() const { return absl::StrCat("http://127.0.0.1:", port_); }

S3ClientOptions S3TestServer::ClientOptions(const std::string& bucket) const {
  S3ClientOptions o;
  o.endpoint = endpoint();
  o.bucket = bucket;
  o.access_key_id = "S3RVER";
  o.secret_access_key = "S3RVER";
  o.request_timeout_s = 60;
  return o;
}

}  // namespace avatar::s3

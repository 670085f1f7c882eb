// Test fixture helpers: an all-in-one server on an unused loopback port with its own
// temporary data_dir, an SDK client for it, and small file utilities.
#ifndef AVATAR_TESTS_INTEGRATION_TEST_SERVER_H_
#define AVATAR_TESTS_INTEGRATION_TEST_SERVER_H_

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "clients/cpp/avatar_client.h"
#include "services/avatard/server.h"

namespace avatar::testing {

// A fresh directory under $TEST_TMPDIR or /tmp, removed by the destructor.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// Training steps of a CreateAvatar job in integration tests (unless the test sets its own).
inline constexpr int kTestTrainSteps = 2;

// CreateAvatar options that run the whole job on the frontal GRID clips in seconds: the yaw
// gate off (the clips never turn), a small turntable and texture. Quality is not the point.
inline v1::AvatarOptions FastAvatarOptions() {
  v1::AvatarOptions o;
  o.set_min_yaw_coverage_deg(-1);
  o.set_turntable_count(40);
  o.set_texture_size(256);
  o.set_texture_views(6);
  return o;
}

class TestServer {
 public:
  // Starts a server in `data_dir` (a new TempDir when empty), on options.listen
  // (default 127.0.0.1:0, an unused loopback port).
  explicit TestServer(ServerOptions options = {}, std::string data_dir = "");
  ~TestServer();

  AvatarServer* server() { return server_.get(); }
  const std::string& address() const { return server_->address(); }
  const std::string& data_dir() const { return data_dir_; }
  // Stops the server (like SIGTERM) and starts a new one on the same data_dir.
  void Restart();
  void Stop();

  std::unique_ptr<AvatarClient> NewClient(const std::string& token = "") const;
  // Raw public-API stub (for protocol-level tests).
  std::unique_ptr<v1::AvatarService::Stub> NewStub() const;

  // Files under <data_dir>/objects/<prefix> (the filesystem object store), as keys.
  std::vector<std::string> ObjectKeys(const std::string& prefix = "") const;

 private:
  ServerOptions options_;
  std::unique_ptr<TempDir> owned_dir_;
  std::string data_dir_;
  std::unique_ptr<AvatarServer> server_;
};

// Polls GetJob until pred(job) holds or timeout_s passes (a test failure); returns the last
// job seen.
v1::Job PollJob(AvatarClient* client, const std::string& id,
                const std::function<bool(const v1::Job&)>& pred, double timeout_s = 120);

// For restart tests: starts a landmarks TrackMotion job on LongClipPath() and returns its id
// once its ingest stage is running and 5 % done (a long stage to interrupt).
std::string StartLongJobInIngest(TestServer& server);
// After the restart: the interrupted ingest ran a second attempt and finished; then cancels
// the job and waits for it to end (the rest of the job is not the point).
void ExpectIngestResumedThenCancel(TestServer& server, const std::string& job_id);

// A loopback TCP port that was free a moment ago.
int PickUnusedPort();

// Absolute path of a file under the repository's tests/data/.
std::string TestDataPath(const std::string& relative);
std::string Sha256OfFile(const std::string& path);
std::string ReadFileOrDie(const std::string& path);
void WriteFileOrDie(const std::string& path, const std::string& data);
// A ~27 s, 360x288 clip made by looping a GRID clip (ffmpeg), cached in /tmp per process.
std::string LongClipPath();

}  // namespace avatar::testing

#endif  // AVATAR_TESTS_INTEGRATION_TEST_SERVER_H_

#include "tests/integration/test_server.h"

#include <gtest/gtest.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/util/ids.h"
#include "common/util/sha256.h"

namespace avatar::testing {
namespace fs = std::filesystem;

TempDir::TempDir() {
  const char* base = std::getenv("TEST_TMPDIR");
  fs::path root = base != nullptr ? fs::path(base) : fs::temp_directory_path();
  path_ = (root / NewId("avatar-test")).string();
  fs::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

TestServer::TestServer(ServerOptions options, std::string data_dir)
    : options_(std::move(options)), data_dir_(std::move(data_dir)) {
  if (data_dir_.empty()) {
    owned_dir_ = std::make_unique<TempDir>();
    data_dir_ = owned_dir_->path();
  }
  options_.data_dir = data_dir_;
  // Integration tests check the plumbing, not the model: a few training steps suffice.
  if (options_.default_train_steps == ServerOptions().default_train_steps) {
    options_.default_train_steps = kTestTrainSteps;
  }
  Restart();
}

TestServer::~TestServer() { Stop(); }

void TestServer::Stop() {
  if (server_) server_->Shutdown();
  server_.reset();
}

void TestServer::Restart() {
  Stop();
  auto server = StartAvatarServer(options_);
  if (!server.ok()) {
    ADD_FAILURE() << "server failed to start: " << server.status();
    std::abort();
  }
  server_ = *std::move(server);
}

std::unique_ptr<AvatarClient> TestServer::NewClient(const std::string& token) const {
  ClientOptions o;
  o.server = address();
  o.token = token;
  o.initial_backoff_s = 0.05;
  auto client = AvatarClient::Connect(o);
  if (!client.ok()) {
    ADD_FAILURE() << client.status();
    std::abort();
  }
  return *std::move(client);
}

std::unique_ptr<v1::AvatarService::Stub> TestServer::NewStub() const {
  return v1::AvatarService::NewStub(
      grpc::CreateChannel(address(), grpc::InsecureChannelCredentials()));
}

std::vector<std::string> TestServer::ObjectKeys(const std::string& prefix) const {
  std::vector<std::string> keys;
  fs::path root = fs::path(data_dir_) / "objects" / "objects";
  if (!fs::exists(root)) return keys;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    std::string key = fs::relative(e.path(), root).string();
    if (key.rfind(prefix, 0) == 0) keys.push_back(key);
  }
  std::sort(keys.begin(), keys.end());
  return keys;
}

v1::Job PollJob(AvatarClient* client, const std::string& id,
                const std::function<bool(const v1::Job&)>& pred, double timeout_s) {
  auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  v1::Job job;
  while (std::chrono::steady_clock::now() < deadline) {
    auto j = client->GetJob(id);
    EXPECT_TRUE(j.ok()) << j.status();
    if (!j.ok()) return job;
    job = *j;
    if (pred(job)) return job;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ADD_FAILURE() << "timed out waiting on job " << id << "; last state "
                << v1::JobState_Name(job.state());
  return job;
}

std::string StartLongJobInIngest(TestServer& server) {
  auto client = server.NewClient();
  auto video = client->Upload(LongClipPath());
  EXPECT_TRUE(video.ok()) << video.status();
  if (!video.ok()) return "";
  v1::MotionOptions mo;  // every frame: a long ingest to interrupt
  mo.set_solver("landmarks");
  auto job = client->TrackMotion(video->video_id(), "", mo);
  EXPECT_TRUE(job.ok()) << job.status();
  if (!job.ok()) return "";
  PollJob(client.get(), job->job_id(), [](const v1::Job& j) {
    return j.stages(0).state() == v1::STAGE_RUNNING && j.stages(0).fraction_done() > 0.05;
  });
  return job->job_id();
}

void ExpectIngestResumedThenCancel(TestServer& server, const std::string& job_id) {
  ASSERT_FALSE(job_id.empty());
  auto client = server.NewClient();
  v1::Job resumed = PollJob(client.get(), job_id, [](const v1::Job& j) {
    return j.stages(0).state() == v1::STAGE_SUCCEEDED || j.state() == v1::FAILED;
  });
  EXPECT_EQ(resumed.stages(0).state(), v1::STAGE_SUCCEEDED) << resumed.DebugString();
  EXPECT_EQ(resumed.stages(0).attempts(), 2);
  ASSERT_TRUE(client->CancelJob(job_id).ok());
  auto done = client->Wait(job_id);
  ASSERT_TRUE(done.ok()) << done.status();
  EXPECT_TRUE(done->state() == v1::CANCELLED || done->state() == v1::SUCCEEDED)
      << done->DebugString();
}

int PickUnusedPort() {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
  socklen_t len = sizeof(addr);
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  close(fd);
  return ntohs(addr.sin_port);
}

std::string TestDataPath(const std::string& relative) {
  return absl::StrCat(AVATAR_SOURCE_DIR, "/tests/data/", relative);
}

std::string ReadFileOrDie(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    ADD_FAILURE() << "cannot read " << path;
    std::abort();
  }
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void WriteFileOrDie(const std::string& path, const std::string& data) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(data.data(), data.size());
  if (!out) {
    ADD_FAILURE() << "cannot write " << path;
    std::abort();
  }
}

std::string Sha256OfFile(const std::string& path) { return Sha256Hex(ReadFileOrDie(path)); }

std::string LongClipPath() {
  static const std::string* path = [] {
    auto* p = new std::string(
        (fs::temp_directory_path() / absl::StrCat("avatar-long-clip-", getpid(), ".mp4")).string());
    const std::string cmd = absl::StrCat(
        "ffmpeg -nostdin -y -loglevel error -stream_loop 8 -i ", TestDataPath("grid/bbaf2n.mpg"),
        " -an -c:v mpeg4 -q:v 6 ", *p);
    if (std::system(cmd.c_str()) != 0) {
      ADD_FAILURE() << "ffmpeg failed: " << cmd;
      std::abort();
    }
    // One clip per test process, removed when the process exits (it used to stay in /tmp).
    std::atexit([] {
      std::error_code ec;
      fs::remove(LongClipPath(), ec);
    });
    return p;
  }();
  return *path;
}

}  // namespace avatar::testing

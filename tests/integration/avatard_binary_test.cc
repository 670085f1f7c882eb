// The real avatard binary: starts, serves, and on SIGTERM stops accepting, leaves the running
// stage resumable, persists and exits 0; a second process on the same data_dir finishes it.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "absl/strings/str_cat.h"
#include "tests/integration/test_server.h"

namespace avatar::testing {
namespace {

constexpr double kMaxShutdownSeconds = 15.0;

pid_t StartAvatard(const std::string& data_dir, const std::string& listen) {
  pid_t pid = fork();
  if (pid == 0) {
    const std::string d = "--data_dir=" + data_dir, l = "--listen=" + listen;
    execl(AVATARD_PATH, AVATARD_PATH, d.c_str(), l.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

std::unique_ptr<AvatarClient> ConnectWhenReady(const std::string& address) {
  ClientOptions o;
  o.server = address;
  o.initial_backoff_s = 0.05;
  auto client = AvatarClient::Connect(o);
  EXPECT_TRUE(client.ok());
  for (int i = 0; i < 200; ++i) {
    auto st = (*client)->GetJob("job_0000000000000000");
    if (st.status().code() == absl::StatusCode::kNotFound) return *std::move(client);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ADD_FAILURE() << "avatard did not come up on " << address;
  return nullptr;
}

// Waits for the child; returns its exit status or -1 after the timeout.
int WaitExit(pid_t pid, double timeout_s) {
  auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return -1;
}

// Heap settings glibc cannot take, or a negative tensor cache, stop the binary before it
// opens anything.
TEST(AvatardBinaryTest, RejectsBadAllocatorFlags) {
  TempDir dir;
  for (const char* flag : {"--malloc_mmap_threshold_mb=64", "--malloc_trim_threshold_mb=-1",
                           "--malloc_trim_threshold_mb=16",  // 16 < the 32 MiB mmap default
                           "--torch_cpu_cache_mb=-1"}) {
    SCOPED_TRACE(flag);
    pid_t pid = fork();
    if (pid == 0) {
      const std::string d = "--data_dir=" + dir.path() + "/data";
      execl(AVATARD_PATH, AVATARD_PATH, d.c_str(), "--listen=127.0.0.1:0", flag,
            static_cast<char*>(nullptr));
      _exit(127);
    }
    EXPECT_EQ(WaitExit(pid, 10), 1);
    EXPECT_FALSE(std::filesystem::exists(dir.path() + "/data")) << "opened the data dir";
  }
}

TEST(AvatardBinaryTest, SigtermMidStageThenResume) {
  TempDir dir;
  const std::string address = absl::StrCat("127.0.0.1:", PickUnusedPort());
  pid_t pid = StartAvatard(dir.path(), address);
  ASSERT_GT(pid, 0);
  auto client = ConnectWhenReady(address);
  ASSERT_NE(client, nullptr);
  auto video = client->Upload(LongClipPath());
  ASSERT_TRUE(video.ok()) << video.status();
  v1::MotionOptions mo;  // every frame: a long ingest to interrupt
  mo.set_solver("landmarks");
  auto job = client->TrackMotion(video->video_id(), "", mo);
  ASSERT_TRUE(job.ok());
  for (int i = 0; i < 1000; ++i) {
    auto j = client->GetJob(job->job_id());
    ASSERT_TRUE(j.ok());
    if (j->stages(0).state() == v1::STAGE_RUNNING && j->stages(0).fraction_done() > 0.05) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  EXPECT_EQ(WaitExit(pid, kMaxShutdownSeconds), 0);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
            kMaxShutdownSeconds);

  pid = StartAvatard(dir.path(), address);
  client = ConnectWhenReady(address);
  ASSERT_NE(client, nullptr);
  // The interrupted ingest runs again and finishes; the rest of the job is not the point.
  v1::Job resumed;
  for (int i = 0; i < 3000; ++i) {
    auto j = client->GetJob(job->job_id());
    ASSERT_TRUE(j.ok()) << j.status();
    resumed = *j;
    if (resumed.stages(0).state() == v1::STAGE_SUCCEEDED || resumed.state() == v1::FAILED) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(resumed.stages(0).state(), v1::STAGE_SUCCEEDED) << resumed.DebugString();
  EXPECT_EQ(resumed.stages(0).attempts(), 2);
  ASSERT_TRUE(client->CancelJob(job->job_id()).ok());
  kill(pid, SIGTERM);
  EXPECT_EQ(WaitExit(pid, kMaxShutdownSeconds), 0);
}

}  // namespace
}  // namespace avatar::testing

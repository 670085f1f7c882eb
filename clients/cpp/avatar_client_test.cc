// AvatarClient against the real all-in-one server started in-process on a free loopback
// port with a temporary data dir: uploads of a real GRID clip (whole, broken half-way and
// resumed), job watching, and downloads resumed after a break.
#include "clients/cpp/avatar_client.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_join.h"
#include "common/util/ids.h"
#include "common/util/sha256.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "services/avatard/server.h"

namespace avatar {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr char kClip[] = AVATAR_SOURCE_DIR "/tests/data/grid/bbaf2n.mpg";
// Small chunks so a 450 KB clip spans several messages and can break in the middle.
constexpr int64_t kTestChunkBytes = 64 << 10;
// Retries in tests: fast, so a regression fails quickly instead of backing off for long.
constexpr double kTestBackoffS = 0.05;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class AvatarClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/avatar_client_test.XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    data_dir_ = tmpl;
    ServerOptions server_options;
    server_options.default_train_steps = 2;  // plumbing tests: a token training run
    server_options.mode = "all";
    server_options.listen = "127.0.0.1:0";
    server_options.data_dir = data_dir_ + "/data";
    auto server = StartAvatarServer(server_options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    client_ = NewClient(ClientOptions());
    clip_ = ReadFile(kClip);
    ASSERT_GT(clip_.size(), 4 * kTestChunkBytes) << kClip;
  }

  void TearDown() override {
    client_.reset();
    if (server_) server_->Shutdown();
    server_.reset();
    std::error_code ec;
    fs::remove_all(data_dir_, ec);
  }

  std::unique_ptr<AvatarClient> NewClient(ClientOptions options) {
    options.server = server_->address();
    options.chunk_bytes = kTestChunkBytes;
    options.initial_backoff_s = kTestBackoffS;
    auto client = AvatarClient::Connect(options);
    EXPECT_TRUE(client.ok()) << client.status();
    return client.ok() ? *std::move(client) : nullptr;
  }

  // Uploads the clip and starts a CreateAvatar job; waits until its ingest manifest exists.
  v1::Job JobWithManifest(std::string* artifact_name) {
    auto video = client_->Upload(kClip);
    EXPECT_TRUE(video.ok()) << video.status();
    if (!video.ok()) return {};
    auto job = client_->CreateAvatar({video->video_id()}, v1::AvatarOptions());
    EXPECT_TRUE(job.ok()) << job.status();
    if (!job.ok()) return {};
    const std::string name = "ingest/" + video->video_id() + "/manifest.json";
    auto has_manifest = [&](const v1::Job& j) {
      for (const auto& a : j.artifacts()) {
        if (a.name() == name) return true;
      }
      return false;
    };
    auto seen = client_->WatchUntil(job->job_id(), has_manifest);
    EXPECT_TRUE(seen.ok()) << seen.status();
    if (!seen.ok()) return {};
    EXPECT_TRUE(has_manifest(*seen)) << seen->DebugString();
    *artifact_name = name;
    return *seen;
  }

  static const v1::Artifact* FindArtifact(const v1::Job& job, const std::string& name) {
    for (const auto& a : job.artifacts()) {
      if (a.name() == name) return &a;
    }
    return nullptr;
  }

  std::string data_dir_;
  std::unique_ptr<AvatarServer> server_;
  std::unique_ptr<AvatarClient> client_;
  std::string clip_;
};

TEST_F(AvatarClientTest, UploadRealClipReturnsItsSha256AndSize) {
  std::vector<int64_t> progress;
  auto video = client_->Upload(kClip, [&](int64_t done, int64_t total) {
    EXPECT_EQ(total, static_cast<int64_t>(clip_.size()));
    progress.push_back(done);
  });
  ASSERT_TRUE(video.ok()) << video.status();
  EXPECT_TRUE(IsWellFormedId(video->video_id(), "vid")) << video->video_id();
  EXPECT_EQ(video->sha256(), Sha256Hex(clip_));
  EXPECT_EQ(video->size_bytes(), static_cast<int64_t>(clip_.size()));
  EXPECT_EQ(video->filename(), "bbaf2n.mpg");
  // GRID clips are 360x288 at 25 fps, 3 s long.
  EXPECT_EQ(video->width(), 360);
  EXPECT_EQ(video->height(), 288);
  EXPECT_NEAR(video->fps(), 25.0, 0.01);
  ASSERT_FALSE(progress.empty());
  EXPECT_EQ(progress.back(), static_cast<int64_t>(clip_.size()));
  EXPECT_TRUE(std::is_sorted(progress.begin(), progress.end()));
}

TEST_F(AvatarClientTest, ResumeUploadBrokenHalfWayContinuesFromCommittedBytes) {
  const int64_t size = static_cast<int64_t>(clip_.size());
  const int64_t break_at = (size / 2 / kTestChunkBytes) * kTestChunkBytes;  // whole chunks
  ClientOptions breaking;
  breaking.test_abort_after_bytes = break_at;
  breaking.test_abort_is_final = true;
  auto broken_client = NewClient(breaking);
  ASSERT_NE(broken_client, nullptr);

  // The server commits what a dropped stream delivered once it notices the drop. Under load
  // the cancel can reach the server before its handler read any chunk (then 0 bytes are
  // committed, which is correct but tests nothing), so the broken upload is tried up to 3
  // times, each polled for up to 10 s.
  absl::StatusOr<v1::Upload> session;
  int64_t committed = 0;
  for (int attempt = 0; attempt < 3 && committed == 0; ++attempt) {
    session = broken_client->StartUpload(kClip);
    ASSERT_TRUE(session.ok()) << session.status();
    EXPECT_EQ(session->committed_bytes(), 0);
    auto broken = broken_client->ResumeUpload(session->upload_id(), kClip);
    ASSERT_EQ(broken.status().code(), absl::StatusCode::kAborted) << broken.status();
    EXPECT_THAT(broken.status().message(), HasSubstr(session->upload_id()));
    EXPECT_THAT(broken.status().message(), HasSubstr("test hook"));
    for (int i = 0; i < 200 && committed == 0; ++i) {
      auto up = client_->GetUpload(session->upload_id());
      ASSERT_TRUE(up.ok()) << up.status();
      committed = up->committed_bytes();
      if (committed == 0) usleep(50 * 1000);
    }
  }
  EXPECT_GT(committed, 0);
  EXPECT_LE(committed, break_at);

  std::vector<int64_t> progress;
  auto video = client_->ResumeUpload(session->upload_id(), kClip,
                                     [&](int64_t done, int64_t) { progress.push_back(done); });
  ASSERT_TRUE(video.ok()) << video.status();
  ASSERT_FALSE(progress.empty());
  EXPECT_EQ(progress.front(), committed);  // continued, not restarted
  EXPECT_EQ(progress.back(), size);
  EXPECT_EQ(video->sha256(), Sha256Hex(clip_));
  EXPECT_EQ(video->size_bytes(), size);
}

// The SDK reconnects by itself after a dropped stream, possibly while the server still
// commits the dropped one: a stale first offset answers FAILED_PRECONDITION (the SDK asks
// GetUpload and continues) and each stream writes its own part keys.
TEST_F(AvatarClientTest, UploadResumesByItselfAfterADroppedStream) {
  ClientOptions dropping;
  dropping.test_abort_after_bytes = 3 * kTestChunkBytes;
  dropping.test_abort_is_final = false;
  auto client = NewClient(dropping);
  ASSERT_NE(client, nullptr);
  std::vector<int64_t> progress;
  auto video = client->Upload(kClip, [&](int64_t done, int64_t) { progress.push_back(done); });
  ASSERT_TRUE(video.ok()) << video.status() << "; progress " << absl::StrJoin(progress, ",");
  EXPECT_EQ(video->sha256(), Sha256Hex(clip_));
  // The break shows as a second start: progress reported the committed offset again.
  int restarts = 0;
  for (size_t i = 1; i < progress.size(); ++i) restarts += progress[i] <= progress[i - 1];
  EXPECT_GE(restarts, 1);
}

TEST_F(AvatarClientTest, ResumeUploadWithAnotherFileIsInvalidArgument) {
  auto session = client_->StartUpload(kClip);
  ASSERT_TRUE(session.ok()) << session.status();
  const std::string other = AVATAR_SOURCE_DIR "/tests/data/grid/brbk7n.mpg";
  auto video = client_->ResumeUpload(session->upload_id(), other);
  EXPECT_EQ(video.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(video.status().message(), HasSubstr("resume it with the same file"));
}

TEST_F(AvatarClientTest, UnknownIdsAreNotFound) {
  auto job = client_->GetJob("job_0123456789abcdef");
  EXPECT_EQ(job.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(job.status().message(), HasSubstr("job_0123456789abcdef"));
  auto watched = client_->Wait("job_0123456789abcdef");
  EXPECT_EQ(watched.status().code(), absl::StatusCode::kNotFound);
  auto upload = client_->GetUpload("upl_0123456789abcdef");
  EXPECT_EQ(upload.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(upload.status().message(), HasSubstr("upl_0123456789abcdef"));
}

TEST_F(AvatarClientTest, DownloadResumesAfterABreakAndVerifiesSha256) {
  std::string name;
  v1::Job job = JobWithManifest(&name);
  ASSERT_FALSE(name.empty());
  const v1::Artifact* artifact = FindArtifact(job, name);
  ASSERT_NE(artifact, nullptr);
  ASSERT_GT(artifact->size_bytes(), 2);

  ClientOptions breaking;
  breaking.test_abort_after_bytes = artifact->size_bytes() / 2;
  breaking.test_abort_is_final = false;
  auto client = NewClient(breaking);
  ASSERT_NE(client, nullptr);
  const std::string out = data_dir_ + "/manifest.json";
  std::vector<int64_t> progress;
  absl::Status st = client->Download(job.job_id(), name, out, [&](int64_t done, int64_t total) {
    EXPECT_EQ(total, artifact->size_bytes());
    progress.push_back(done);
  });
  ASSERT_TRUE(st.ok()) << st;
  const std::string bytes = ReadFile(out);
  EXPECT_EQ(static_cast<int64_t>(bytes.size()), artifact->size_bytes());
  EXPECT_EQ(Sha256Hex(bytes), artifact->sha256());
  // Resumed at the break: the first progress value is the break offset, and nothing was
  // received twice (progress never goes back).
  ASSERT_GE(progress.size(), 2u);
  EXPECT_EQ(progress.front(), artifact->size_bytes() / 2);
  EXPECT_TRUE(std::is_sorted(progress.begin(), progress.end()));
  EXPECT_EQ(progress.back(), artifact->size_bytes());
  client_->CancelJob(job.job_id()).IgnoreError();
}

TEST_F(AvatarClientTest, FailedDownloadLeavesNoFileBehind) {
  std::string name;
  v1::Job job = JobWithManifest(&name);
  ASSERT_FALSE(name.empty());
  ClientOptions breaking;
  breaking.test_abort_after_bytes = 1;
  breaking.test_abort_is_final = true;
  auto client = NewClient(breaking);
  ASSERT_NE(client, nullptr);
  const std::string dir = data_dir_ + "/out";
  fs::create_directories(dir);
  absl::Status st = client->Download(job.job_id(), name, dir + "/manifest.json");
  EXPECT_EQ(st.code(), absl::StatusCode::kAborted) << st;
  EXPECT_TRUE(fs::is_empty(dir)) << "partial or temp file left in " << dir;

  // Unknown artifact: NOT_FOUND from the server, and again nothing written.
  st = client_->Download(job.job_id(), "no-such.glb", dir + "/x.glb");
  EXPECT_EQ(st.code(), absl::StatusCode::kNotFound) << st;
  EXPECT_THAT(st.message(), HasSubstr("no-such.glb"));
  EXPECT_TRUE(fs::is_empty(dir));
  client_->CancelJob(job.job_id()).IgnoreError();
}

TEST_F(AvatarClientTest, WaitReturnsTheFinishedJobAndListJobsFindsIt) {
  auto video = client_->Upload(kClip);
  ASSERT_TRUE(video.ok()) << video.status();
  auto job = client_->CreateAvatar({video->video_id()}, v1::AvatarOptions(), "key-1");
  ASSERT_TRUE(job.ok()) << job.status();
  // Same key, same request: the same job back.
  auto again = client_->CreateAvatar({video->video_id()}, v1::AvatarOptions(), "key-1");
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->job_id(), job->job_id());
  // Cancel so the test does not depend on which later stages this build has.
  auto cancelled = client_->CancelJob(job->job_id());
  ASSERT_TRUE(cancelled.ok()) << cancelled.status();
  int updates = 0;
  v1::Job last_update;
  auto final_job = client_->Wait(job->job_id(), [&](const v1::Job& j) {
    ++updates;
    last_update = j;
  });
  ASSERT_TRUE(final_job.ok()) << final_job.status();
  EXPECT_TRUE(IsTerminal(final_job->state())) << final_job->DebugString();
  EXPECT_GE(updates, 1);
  EXPECT_EQ(last_update.state(), final_job->state());

  auto jobs = client_->ListAllJobs();
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  ASSERT_EQ(jobs->size(), 1u);
  EXPECT_EQ((*jobs)[0].job_id(), job->job_id());
}

TEST(AvatarClientAuthTest, BearerTokenIsSentOnEveryCallAndTenantsAreIsolated) {
  char tmpl[] = "/tmp/avatar_client_auth_test.XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  {
    std::ofstream tokens(dir + "/tokens");
    tokens << "secret-alice-0123456 alice\nsecret-bob-01234567 bob\n";
  }
  ServerOptions server_options;
  server_options.default_train_steps = 2;  // plumbing tests: a token training run
  server_options.data_dir = dir + "/data";
  server_options.auth_tokens_file = dir + "/tokens";
  auto server = StartAvatarServer(server_options);
  ASSERT_TRUE(server.ok()) << server.status();
  auto connect = [&](const std::string& token) {
    ClientOptions options;
    options.server = (*server)->address();
    options.token = token;
    auto client = AvatarClient::Connect(options);
    EXPECT_TRUE(client.ok()) << client.status();
    return *std::move(client);
  };
  auto anonymous = connect("");
  auto job = anonymous->GetJob("job_0123456789abcdef");
  EXPECT_EQ(job.status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_THAT(job.status().message(), HasSubstr("authorization: Bearer"));
  auto wrong = connect("secret-nobody-01234");
  job = wrong->GetJob("job_0123456789abcdef");
  EXPECT_EQ(job.status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_THAT(job.status().message(), HasSubstr("unknown token"));

  // Streaming and unary calls both carry the token.
  auto alice = connect("secret-alice-0123456");
  auto video = alice->Upload(kClip);
  ASSERT_TRUE(video.ok()) << video.status();
  auto created = alice->CreateAvatar({video->video_id()}, v1::AvatarOptions());
  ASSERT_TRUE(created.ok()) << created.status();
  auto cancelled = alice->CancelJob(created->job_id());
  ASSERT_TRUE(cancelled.ok()) << cancelled.status();
  auto finished = alice->Wait(created->job_id());
  ASSERT_TRUE(finished.ok()) << finished.status();

  auto bob = connect("secret-bob-01234567");
  job = bob->GetJob(created->job_id());
  EXPECT_EQ(job.status().code(), absl::StatusCode::kNotFound);
  auto deleted = bob->DeleteVideo(video->video_id());
  EXPECT_EQ(deleted.status().code(), absl::StatusCode::kNotFound);
  auto bob_jobs = bob->ListAllJobs();
  ASSERT_TRUE(bob_jobs.ok()) << bob_jobs.status();
  EXPECT_TRUE(bob_jobs->empty());
  // Alice still owns her video.
  auto alice_deleted = alice->DeleteVideo(video->video_id());
  ASSERT_TRUE(alice_deleted.ok()) << alice_deleted.status();
  EXPECT_GE(*alice_deleted, 1);

  anonymous.reset();
  wrong.reset();
  alice.reset();
  bob.reset();
  (*server)->Shutdown();
  server->reset();  // Closes the job store before its files are removed.
  std::error_code ec;
  fs::remove_all(dir, ec);
}

}  // namespace
}  // namespace avatar

// Distributed mode in one test process: a coordinator and a remote ingestion worker, each
// its own server on loopback with its own data_dir; the worker reads and writes objects
// through the coordinator's StorageService, authenticated by the internal token.
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "tests/integration/test_server.h"

namespace avatar::testing {
namespace {

constexpr char kInternalToken[] = "cluster-secret-0123456789";

struct Cluster {
  explicit Cluster(const std::string& worker_token = kInternalToken) {
    const std::string coordinator_addr = absl::StrCat("127.0.0.1:", PickUnusedPort());
    ServerOptions w;
    w.mode = "ingestion";
    w.internal_token = worker_token;
    w.storage_address = coordinator_addr;
    worker = std::make_unique<TestServer>(w);
    ServerOptions c;
    c.mode = "coordinator";
    c.listen = coordinator_addr;
    c.internal_token = kInternalToken;
    c.worker_addresses["ingestion"] = worker->address();
    c.max_stage_attempts = 2;
    c.retry_backoff_s = 0.05;
    coordinator = std::make_unique<TestServer>(c);
  }
  std::unique_ptr<TestServer> worker;
  std::unique_ptr<TestServer> coordinator;
};

TEST(DistributedTest, RemoteWorkerRunsIngestThroughStorageService) {
  Cluster cluster;
  auto client = cluster.coordinator->NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok()) << video.status();
  auto job = client->CreateAvatar({video->video_id()}, FastAvatarOptions());
  ASSERT_TRUE(job.ok());
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  // ingest, analyze and curate ran on the remote ingestion worker, the rest in the
  // coordinator's process; the job made its avatar.
  EXPECT_EQ(done->state(), v1::SUCCEEDED) << done->DebugString();
  for (const auto& s : done->stages()) EXPECT_EQ(s.state(), v1::STAGE_SUCCEEDED) << s.name();
  EXPECT_FALSE(done->avatar_id().empty());
  // The frames live in the coordinator's store; the worker kept none of its own.
  EXPECT_FALSE(cluster.coordinator
                   ->ObjectKeys(absl::StrCat("tenants/default/jobs/", job->job_id(), "/ingest/"))
                   .empty());
  EXPECT_TRUE(cluster.worker->ObjectKeys().empty());
}

TEST(DistributedTest, WrongInternalTokenFailsClearly) {
  Cluster cluster("another-secret-0000000");
  auto client = cluster.coordinator->NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok());
  auto job = client->CreateAvatar({video->video_id()}, v1::AvatarOptions());
  ASSERT_TRUE(job.ok());
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  EXPECT_EQ(done->state(), v1::FAILED);
  EXPECT_EQ(done->error_code(), "UNAUTHENTICATED");
  EXPECT_NE(done->error_message().find("internal token required"), std::string::npos);
}

TEST(DistributedTest, UnreachableWorkerRetriesThenFailsUnavailable) {
  ServerOptions c;
  c.mode = "coordinator";
  c.internal_token = kInternalToken;
  c.worker_addresses["ingestion"] = absl::StrCat("127.0.0.1:", PickUnusedPort());
  c.max_stage_attempts = 3;
  c.retry_backoff_s = 0.05;
  TestServer coordinator(c);
  auto client = coordinator.NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok());
  auto job = client->CreateAvatar({video->video_id()}, v1::AvatarOptions());
  ASSERT_TRUE(job.ok());
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  EXPECT_EQ(done->error_code(), "UNAVAILABLE");
  EXPECT_NE(done->error_message().find("ingestion worker unavailable after 3 attempts"),
            std::string::npos)
      << done->error_message();
  EXPECT_EQ(done->stages(0).attempts(), 3);
}

TEST(DistributedTest, DistributedModesRequireInternalToken) {
  ServerOptions c;
  c.mode = "coordinator";
  c.data_dir = "/tmp/unused";
  EXPECT_EQ(c.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(c.Validate().message().find("internal token"), std::string::npos);
  ServerOptions w;
  w.mode = "ingestion";
  w.data_dir = "/tmp/unused";
  w.internal_token = kInternalToken;
  EXPECT_NE(w.Validate().message().find("coordinator's address for storage"), std::string::npos);
}

}  // namespace
}  // namespace avatar::testing

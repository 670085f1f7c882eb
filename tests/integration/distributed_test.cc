// Distributed mode in one test process: a coordinator and a remote ingestion worker, each
// its own server on loopback with its own data_dir; the worker reads and writes objects
// through the coordinator's StorageService, authenticated by the internal token.
#include <gtest/gtest.h>

#include <libpq-fe.h>

#include <stdlib.h>

#include <chrono>
#include <filesystem>
#include <future>
#include <mutex>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/objstore/s3_object_store.h"
#include "common/postgres/postgres_test_server.h"
#include "common/s3/s3_test_server.h"
#include "tests/integration/test_server.h"

namespace avatar::testing {
namespace {

constexpr char kInternalToken[] = "cluster-secret-0123456789";

// A coordinator (mode "all") whose job store is `schema` on the test's PostgreSQL server.
ServerOptions OnPostgres(const PostgresTestServer& pg, const std::string& schema) {
  ServerOptions o;
  o.job_store = absl::StrCat("postgresql://avatar@127.0.0.1:", pg.port(), "/postgres");
  o.job_store_schema = schema;
  return o;
}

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

// Past one machine the coordinator keeps its jobs in PostgreSQL (a real server this test
// starts): a job interrupted by a coordinator shutdown is resumed by the next coordinator
// from the database, and no SQLite file is written.
TEST(DistributedTest, CoordinatorOnPostgresResumesJobAfterRestart) {
  absl::StatusOr<std::unique_ptr<PostgresTestServer>> pg = PostgresTestServer::Start();
  ASSERT_TRUE(pg.ok()) << pg.status();
  ServerOptions options = OnPostgres(**pg, "coordinator");
  TestServer server(options);
  const std::string job_id = StartLongJobInIngest(server);
  server.Restart();  // shutdown mid-stage, then a new coordinator on the same database
  ExpectIngestResumedThenCancel(server, job_id);
  EXPECT_FALSE(std::filesystem::exists(server.data_dir() + "/jobs.sqlite"));

  // The job's record is the database's, in the configured schema.
  PGconn* c = PQconnectdb((*pg)->conninfo().c_str());
  PGresult* r = PQexec(c, absl::StrCat("SELECT kind, state FROM coordinator.records WHERE id = '",
                                       job_id, "'").c_str());
  ASSERT_EQ(PQresultStatus(r), PGRES_TUPLES_OK) << PQerrorMessage(c);
  ASSERT_EQ(PQntuples(r), 1);
  EXPECT_STREQ(PQgetvalue(r, 0, 0), "job");
  const std::string state = PQgetvalue(r, 0, 1);
  EXPECT_TRUE(state == "CANCELLED" || state == "SUCCEEDED") << state;
  PQclear(r);
  PQfinish(c);
}

// The whole shared-systems deployment: objects in an S3 bucket (s3rver) with their catalog
// and the job records in PostgreSQL. The remote ingestion worker reads and writes the bucket
// itself (no StorageService), and no host keeps objects on its own disk.
TEST(DistributedTest, CoordinatorAndWorkerOnS3AndPostgres) {
  absl::StatusOr<std::unique_ptr<PostgresTestServer>> pg = PostgresTestServer::Start();
  ASSERT_TRUE(pg.ok()) << pg.status();
  absl::StatusOr<std::unique_ptr<s3::S3TestServer>> s3 = s3::S3TestServer::Start(AVATAR_SOURCE_DIR);
  ASSERT_TRUE(s3.ok()) << s3.status();
  const s3::S3ClientOptions bucket = (*s3)->ClientOptions("avatar-cluster");
  auto admin = s3::S3Client::Create(bucket);
  ASSERT_TRUE(admin.ok());
  ASSERT_TRUE((*admin)->CreateBucket().ok());
  ::setenv("AWS_ACCESS_KEY_ID", bucket.access_key_id.c_str(), 1);
  ::setenv("AWS_SECRET_ACCESS_KEY", bucket.secret_access_key.c_str(), 1);

  ServerOptions shared = OnPostgres(**pg, "cluster");
  shared.object_store = "s3://avatar-cluster/prod";
  shared.s3_endpoint = (*s3)->endpoint();
  shared.internal_token = kInternalToken;
  ServerOptions w = shared;
  w.mode = "ingestion";
  TestServer worker(w);
  ServerOptions c = shared;
  c.mode = "coordinator";
  c.worker_addresses["ingestion"] = worker.address();
  TestServer coordinator(c);

  auto client = coordinator.NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok()) << video.status();
  auto job = client->CreateAvatar({video->video_id()}, FastAvatarOptions());
  ASSERT_TRUE(job.ok()) << job.status();
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok()) << done.status();
  ASSERT_EQ(done->state(), v1::SUCCEEDED) << done->DebugString();
  const std::string glb = coordinator.data_dir() + "/avatar.glb";
  ASSERT_TRUE(client->Download(job->job_id(), "avatar.glb", glb).ok());
  EXPECT_GT(std::filesystem::file_size(glb), 10000u);

  // Every object is in the bucket's catalog, the worker's frames included; neither host
  // wrote objects to its own data_dir.
  S3ObjectStoreOptions so;
  so.s3 = bucket;
  so.blob_prefix = "prod/";
  so.catalog_conninfo = shared.job_store;
  so.catalog_schema = "cluster";
  auto store = OpenS3ObjectStore(so);
  ASSERT_TRUE(store.ok()) << store.status();
  auto frames = (*store)->List(absl::StrCat("tenants/default/jobs/", job->job_id(), "/ingest/"));
  ASSERT_TRUE(frames.ok()) << frames.status();
  EXPECT_GT(frames->objects.size(), 10u);
  auto avatar = (*store)->Stat(absl::StrCat("tenants/default/jobs/", job->job_id(),
                                            "/export/avatar.glb"));
  EXPECT_TRUE(avatar.ok()) << avatar.status();
  EXPECT_TRUE(coordinator.ObjectKeys().empty());
  EXPECT_TRUE(worker.ObjectKeys().empty());
}

// One coordinator per schema: a second one is refused while the first runs, starts once the
// first is gone, and a coordinator whose lease session breaks (the database restarted) stops
// rather than risk running jobs another coordinator took over.
TEST(DistributedTest, CoordinatorLeaseOnPostgres) {
  absl::StatusOr<std::unique_ptr<PostgresTestServer>> pg = PostgresTestServer::Start();
  ASSERT_TRUE(pg.ok()) << pg.status();
  ServerOptions o = OnPostgres(**pg, "leased");
  TempDir first_dir, second_dir;
  o.data_dir = first_dir.path();
  absl::StatusOr<std::unique_ptr<AvatarServer>> first = StartAvatarServer(o);
  ASSERT_TRUE(first.ok()) << first.status();
  o.data_dir = second_dir.path();
  absl::StatusOr<std::unique_ptr<AvatarServer>> second = StartAvatarServer(o);
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition) << second.status();
  EXPECT_NE(second.status().message().find("is held by \"avatard coordinator on"),
            std::string::npos)
      << second.status();
  first->reset();  // shuts down and releases the lease
  second = StartAvatarServer(o);
  ASSERT_TRUE(second.ok()) << second.status();

  ASSERT_TRUE((*pg)->Stop().ok());
  auto stopped = std::async(std::launch::async, [&] { (*second)->Wait(); });
  ASSERT_EQ(stopped.wait_for(std::chrono::seconds(20)), std::future_status::ready)
      << "the coordinator kept running without its lease";
  const absl::Status reason = (*second)->shutdown_reason();
  EXPECT_EQ(reason.code(), absl::StatusCode::kUnavailable) << reason;
  EXPECT_NE(reason.message().find("lost the coordinator's lease"), std::string::npos);
}

// A hot standby (ServerOptions::standby) waits while the active coordinator holds the lease,
// opening no port, and takes over when it stops: it resumes the job the active one was
// running. The two share a data_dir here (the filesystem object store); past one host they
// share an S3 bucket instead.
TEST(DistributedTest, StandbyCoordinatorTakesOverARunningJob) {
  absl::StatusOr<std::unique_ptr<PostgresTestServer>> pg = PostgresTestServer::Start();
  ASSERT_TRUE(pg.ok()) << pg.status();
  ServerOptions o = OnPostgres(**pg, "standby");
  TempDir dir;
  TestServer active(o, dir.path());

  ServerOptions s = o;
  s.standby = true;
  s.standby_poll_s = 0.2;
  std::mutex mu;
  std::vector<std::string> heard;
  s.on_standby = [&](const absl::Status& why) {
    std::lock_guard<std::mutex> lock(mu);
    heard.push_back(absl::StrCat(absl::StatusCodeToString(why.code()), ": ", why.message()));
  };
  auto standby = std::async(std::launch::async,
                            [&] { return std::make_unique<TestServer>(s, dir.path()); });
  EXPECT_EQ(standby.wait_for(std::chrono::seconds(1)), std::future_status::timeout)
      << "the standby started while the active coordinator held the lease";
  const std::string job_id = StartLongJobInIngest(active);
  EXPECT_EQ(standby.wait_for(std::chrono::seconds(0)), std::future_status::timeout)
      << "the standby started while the active coordinator held the lease";
  {
    std::lock_guard<std::mutex> lock(mu);
    ASSERT_EQ(heard.size(), 1u);  // told once: the holder did not change
    EXPECT_NE(heard[0].find("FAILED_PRECONDITION"), std::string::npos) << heard[0];
    EXPECT_NE(heard[0].find("is held by \"avatard coordinator on"), std::string::npos) << heard[0];
  }

  const auto stopped_at = std::chrono::steady_clock::now();
  active.Stop();  // mid-stage, like SIGTERM: the lease is released with its session
  ASSERT_EQ(standby.wait_for(std::chrono::seconds(20)), std::future_status::ready)
      << "the standby did not take over";
  const double takeover_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - stopped_at).count();
  std::unique_ptr<TestServer> taken_over = standby.get();
  EXPECT_LT(takeover_s, 10) << "seconds from the active coordinator's stop to the standby's start";
  ExpectIngestResumedThenCancel(*taken_over, job_id);
}

// The backend pids of the coordinators' lease sessions that do not hold an advisory lock (a
// waiting standby's), as a sorted list.
std::vector<std::string> WaitingLeaseSessions(const PostgresTestServer& pg) {
  PGconn* c = PQconnectdb(pg.conninfo().c_str());
  PGresult* r = PQexec(c,
                       "SELECT a.pid FROM pg_stat_activity a WHERE a.application_name LIKE "
                       "'avatard coordinator on %' AND NOT EXISTS (SELECT 1 FROM pg_locks l "
                       "WHERE l.pid = a.pid AND l.locktype = 'advisory' AND l.granted) "
                       "ORDER BY a.pid");
  std::vector<std::string> pids;
  if (PQresultStatus(r) == PGRES_TUPLES_OK) {
    for (int i = 0; i < PQntuples(r); ++i) pids.push_back(PQgetvalue(r, i, 0));
  } else {
    ADD_FAILURE() << PQresultErrorMessage(r);
  }
  PQclear(r);
  PQfinish(c);
  return pids;
}

// A standby that is told to stop (avatard: SIGTERM) while it waits returns CANCELLED at once,
// having started nothing; the active coordinator is untouched. While it waits it keeps one
// session (it does not reconnect at every poll).
TEST(DistributedTest, StandbyStopsWaitingWhenCancelled) {
  absl::StatusOr<std::unique_ptr<PostgresTestServer>> pg = PostgresTestServer::Start();
  ASSERT_TRUE(pg.ok()) << pg.status();
  ServerOptions o = OnPostgres(**pg, "standby_cancel");
  TestServer active(o);
  TempDir standby_dir;
  ServerOptions s = o;
  s.data_dir = standby_dir.path();
  s.standby = true;
  s.standby_poll_s = 0.1;
  CancelToken stop;
  s.cancel = &stop;
  auto standby = std::async(std::launch::async, [&] { return StartAvatarServer(s); });
  EXPECT_EQ(standby.wait_for(std::chrono::milliseconds(500)), std::future_status::timeout);
  const std::vector<std::string> waiting = WaitingLeaseSessions(**pg);
  EXPECT_EQ(waiting.size(), 1u);
  EXPECT_EQ(standby.wait_for(std::chrono::milliseconds(500)), std::future_status::timeout);
  EXPECT_EQ(WaitingLeaseSessions(**pg), waiting) << "the standby's session changed while it waited";
  stop.Cancel();
  ASSERT_EQ(standby.wait_for(std::chrono::seconds(2)), std::future_status::ready)
      << "the standby kept waiting after it was cancelled";
  absl::StatusOr<std::unique_ptr<AvatarServer>> result = standby.get();
  EXPECT_EQ(result.status().code(), absl::StatusCode::kCancelled) << result.status();
  EXPECT_NE(result.status().message().find("stopped waiting; the lease"), std::string::npos)
      << result.status();
  auto client = active.NewClient();
  EXPECT_TRUE(client->ListJobs(10).ok());  // the active one still serves
}

TEST(DistributedTest, JobStoreOptionIsChecked) {
  ServerOptions o;
  o.data_dir = "/tmp/unused";
  o.job_store = "/var/lib/avatar/jobs.db";
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  o.job_store = "postgresql://avatar@db/avatar";
  EXPECT_TRUE(o.Validate().ok()) << o.Validate();
  o.mode = "ingestion";
  o.internal_token = kInternalToken;
  o.storage_address = "coordinator:50051";
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(o.Validate().message().find("keeps no job records"), std::string::npos);
  o.object_store = "s3://bucket/prefix";  // a worker on S3 needs the catalog's database
  EXPECT_TRUE(o.Validate().ok()) << o.Validate();
  o.storage_address.clear();
  EXPECT_TRUE(o.Validate().ok()) << o.Validate();
  o.job_store.clear();
  EXPECT_NE(o.Validate().message().find("catalog in PostgreSQL"), std::string::npos);
  o.object_store = "gs://bucket";
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);

  ServerOptions standby;  // the lease a standby waits for lives in PostgreSQL
  standby.data_dir = "/tmp/unused";
  standby.standby = true;
  EXPECT_EQ(standby.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(standby.Validate().message().find("standby is for a coordinator on a PostgreSQL"),
            std::string::npos);
  standby.job_store = "postgresql://avatar@db/avatar";
  EXPECT_TRUE(standby.Validate().ok()) << standby.Validate();
  standby.standby_poll_s = 0;
  EXPECT_EQ(standby.Validate().code(), absl::StatusCode::kInvalidArgument);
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

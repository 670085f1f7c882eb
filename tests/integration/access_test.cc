// Access control: bearer tokens, tenant isolation on every RPC that takes an id, and TLS.
#include <gtest/gtest.h>

#include <filesystem>

#include "absl/strings/str_cat.h"
#include "avatar/v1/coordinator_store.pb.h"
#include "common/jobstore/sqlite_job_store.h"
#include "tests/integration/test_server.h"

namespace avatar::testing {
namespace {

constexpr char kTokenA[] = "token-aaaaaaaaaaaaaaaa";
constexpr char kTokenB[] = "token-bbbbbbbbbbbbbbbb";

class AccessTest : public ::testing::Test {
 protected:
  static ServerOptions Options(const std::string& tokens_file) {
    ServerOptions o;
    o.auth_tokens_file = tokens_file;
    return o;
  }
  static std::string TokensFile(const TempDir& dir) {
    std::string path = dir.path() + "/tokens";
    WriteFileOrDie(path, absl::StrCat("# token tenant\n", kTokenA, " alice\n", kTokenB, " bob\n"));
    return path;
  }

  TempDir dir_;
  TestServer server_{Options(TokensFile(dir_))};
};

TEST_F(AccessTest, MissingOrUnknownTokenIsUnauthenticated) {
  auto anonymous = server_.NewClient("");
  auto st = anonymous->ListJobs();
  EXPECT_EQ(st.status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_NE(st.status().message().find("missing 'authorization: Bearer <token>'"),
            std::string::npos);
  auto wrong = server_.NewClient("token-zzzzzzzzzzzzzzzz");
  auto st2 = wrong->GetJob("job_0000000000000000");
  EXPECT_EQ(st2.status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(st2.status().message(), "unknown token");
  EXPECT_EQ(wrong->Upload(TestDataPath("grid/bbaf2n.mpg")).status().code(),
            absl::StatusCode::kUnauthenticated);
}

TEST_F(AccessTest, TenantsSeeOnlyTheirOwnData) {
  auto alice = server_.NewClient(kTokenA);
  auto bob = server_.NewClient(kTokenB);
  auto video = alice->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok()) << video.status();
  auto job = alice->CreateAvatar({video->video_id()}, v1::AvatarOptions());
  ASSERT_TRUE(job.ok());
  auto done = alice->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  ASSERT_GT(done->artifacts_size(), 0);
  const std::string artifact = done->artifacts(0).name();
  auto open_upload = alice->StartUpload(TestDataPath("grid/brbk7n.mpg"));
  ASSERT_TRUE(open_upload.ok()) << open_upload.status();

  // An avatar owned by alice, written straight into the job store (no export stage yet).
  {
    SqliteJobStoreOptions js;
    js.path = server_.data_dir() + "/jobs.sqlite";
    auto store = OpenSqliteJobStore(js);
    ASSERT_TRUE(store.ok()) << store.status();
    v1::AvatarRecordData a;
    a.set_avatar_id("avt_00000000000000aa");
    a.set_glb_key("tenants/alice/avatars/avt_00000000000000aa/avatar.glb");
    Record r;
    r.kind = "avatar";
    r.id = a.avatar_id();
    r.tenant = "alice";
    r.state = "READY";
    r.data = a.SerializeAsString();
    ASSERT_TRUE((*store)->Create(r).ok());
  }

  auto expect_not_found = [](const absl::Status& st, const std::string& what) {
    EXPECT_EQ(st.code(), absl::StatusCode::kNotFound) << what << ": " << st;
    EXPECT_NE(st.message().find("not found"), std::string::npos) << what << ": " << st;
  };
  expect_not_found(bob->GetUpload(open_upload->upload_id()).status(), "GetUpload");
  expect_not_found(bob->ResumeUpload(open_upload->upload_id(), TestDataPath("grid/brbk7n.mpg"))
                       .status(),
                   "UploadVideo");
  expect_not_found(bob->CreateAvatar({video->video_id()}, {}).status(), "CreateAvatar");
  expect_not_found(bob->TrackMotion(video->video_id(), "", {}).status(), "TrackMotion");
  auto own = alice->TrackMotion(video->video_id(), "avt_00000000000000aa", {});
  ASSERT_TRUE(own.ok()) << "alice can use her own avatar: " << own.status();
  EXPECT_EQ(own->avatar_id(), "avt_00000000000000aa");
  expect_not_found(bob->TrackMotion(video->video_id(), "avt_00000000000000aa", {}).status(),
                   "TrackMotion avatar");
  expect_not_found(bob->GetJob(job->job_id()).status(), "GetJob");
  expect_not_found(bob->Wait(job->job_id()).status(), "WatchJob");
  expect_not_found(bob->CancelJob(job->job_id()).status(), "CancelJob");
  expect_not_found(bob->Download(job->job_id(), artifact, dir_.path() + "/stolen"), "Download");
  EXPECT_FALSE(std::filesystem::exists(dir_.path() + "/stolen"));
  expect_not_found(bob->DeleteVideo(video->video_id()).status(), "DeleteVideo");
  expect_not_found(bob->DeleteAvatar("avt_00000000000000aa").status(), "DeleteAvatar");
  auto bob_jobs = bob->ListJobs();
  ASSERT_TRUE(bob_jobs.ok());
  EXPECT_EQ(bob_jobs->jobs_size(), 0);

  // Alice still has everything, and every object lives under her tenant prefix.
  EXPECT_TRUE(alice->GetJob(job->job_id()).ok());
  EXPECT_TRUE(alice->Download(job->job_id(), artifact, dir_.path() + "/mine").ok());
  EXPECT_TRUE(alice->DeleteAvatar("avt_00000000000000aa").ok());
  auto keys = server_.ObjectKeys();
  ASSERT_FALSE(keys.empty());
  for (const auto& k : keys) EXPECT_EQ(k.rfind("tenants/alice/", 0), 0u) << k;
}

TEST(TlsTest, ServesTlsOnly) {
  TempDir dir;
  const std::string cert = dir.path() + "/cert.pem", key = dir.path() + "/key.pem";
  const std::string cmd = absl::StrCat(
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost "
      "-addext subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout ", key, " -out ", cert,
      " 2>/dev/null");
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  ServerOptions o;
  o.tls_cert_file = cert;
  o.tls_key_file = key;
  TestServer server(o);

  ClientOptions co;
  co.server = server.address();
  co.tls = true;
  co.tls_ca_file = cert;
  co.max_retries = 1;
  auto tls_client = AvatarClient::Connect(co);
  ASSERT_TRUE(tls_client.ok()) << tls_client.status();
  auto st = (*tls_client)->GetJob("job_0000000000000000");
  EXPECT_EQ(st.status().code(), absl::StatusCode::kNotFound) << st.status();

  ClientOptions plain = co;
  plain.tls = false;
  plain.tls_ca_file.clear();
  plain.rpc_timeout_s = 3;
  auto plain_client = AvatarClient::Connect(plain);
  ASSERT_TRUE(plain_client.ok());
  auto st2 = (*plain_client)->GetJob("job_0000000000000000");
  EXPECT_EQ(st2.status().code(), absl::StatusCode::kUnavailable) << st2.status();
}

}  // namespace
}  // namespace avatar::testing

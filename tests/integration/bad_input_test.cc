// Bad input at the API edge: each case asserts the gRPC code, the message a user sees, and
// that nothing is left behind (no partial object, no upload session, no orphan job).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "absl/strings/str_cat.h"
#include "common/util/sha256.h"
#include "tests/integration/test_server.h"

namespace avatar::testing {
namespace {

struct Chunk {
  int64_t offset;
  std::string data;
};

grpc::Status RawUpload(v1::AvatarService::Stub* stub, const std::string& upload_id,
                       const std::vector<Chunk>& chunks, bool finish, const std::string& sha,
                       v1::UploadVideoResponse* resp) {
  grpc::ClientContext ctx;
  auto writer = stub->UploadVideo(&ctx, resp);
  for (size_t i = 0; i < chunks.size(); ++i) {
    v1::UploadVideoRequest req;
    req.set_upload_id(upload_id);
    req.set_offset(chunks[i].offset);
    req.set_data(chunks[i].data);
    if (finish && i + 1 == chunks.size()) {
      req.set_finish(true);
      req.set_sha256(sha);
    }
    if (!writer->Write(req)) break;
  }
  writer->WritesDone();
  return writer->Finish();
}

std::string StartRaw(v1::AvatarService::Stub* stub, int64_t size) {
  grpc::ClientContext ctx;
  v1::StartUploadRequest req;
  req.set_filename("test.bin");
  req.set_size_bytes(size);
  v1::Upload up;
  grpc::Status st = stub->StartUpload(&ctx, req, &up);
  EXPECT_TRUE(st.ok()) << st.error_message();
  return up.upload_id();
}

grpc::StatusCode GetUploadCode(v1::AvatarService::Stub* stub, const std::string& id) {
  grpc::ClientContext ctx;
  v1::GetUploadRequest req;
  req.set_upload_id(id);
  v1::Upload up;
  return stub->GetUpload(&ctx, req, &up).error_code();
}

class BadInputTest : public ::testing::Test {
 protected:
  void ExpectNothingLeft() {
    EXPECT_TRUE(server_.ObjectKeys("tenants/").empty())
        << "left behind: " << server_.ObjectKeys("tenants/").front();
    auto jobs = client_->ListJobs();
    ASSERT_TRUE(jobs.ok());
    EXPECT_EQ(jobs->jobs_size(), 0);
  }
  void ExpectUploadRejected(const std::string& path, absl::StatusCode code,
                            const std::string& message) {
    auto video = client_->Upload(path);
    EXPECT_EQ(video.status().code(), code) << video.status();
    EXPECT_NE(video.status().message().find(message), std::string::npos) << video.status();
    ExpectNothingLeft();
  }

  TestServer server_;
  std::unique_ptr<AvatarClient> client_ = server_.NewClient();
  std::unique_ptr<v1::AvatarService::Stub> stub_ = server_.NewStub();
  TempDir tmp_;
};

TEST_F(BadInputTest, ZeroByteUpload) {
  ExpectUploadRejected(TestDataPath("media/empty.mp4"), absl::StatusCode::kInvalidArgument,
                       "empty file");
}

TEST_F(BadInputTest, RandomBytes) {
  ExpectUploadRejected(TestDataPath("media/random.bin"), absl::StatusCode::kInvalidArgument,
                       "video rejected");
}

TEST_F(BadInputTest, TruncatedMp4) {
  ExpectUploadRejected(TestDataPath("media/truncated.mp4"), absl::StatusCode::kInvalidArgument,
                       "video rejected");
  ExpectUploadRejected(TestDataPath("media/truncated_nomoov.mp4"),
                       absl::StatusCode::kInvalidArgument, "video rejected");
}

TEST_F(BadInputTest, TooShortAndTooSmallVideos) {
  ExpectUploadRejected(TestDataPath("media/short_0p2s.mp4"), absl::StatusCode::kInvalidArgument,
                       "duration");
  ExpectUploadRejected(TestDataPath("media/tiny_32x24.mp4"), absl::StatusCode::kInvalidArgument,
                       "64");
}

TEST_F(BadInputTest, Sha256Mismatch) {
  const std::string data = ReadFileOrDie(TestDataPath("grid/bbaf2n.mpg"));
  const std::string id = StartRaw(stub_.get(), data.size());
  v1::UploadVideoResponse resp;
  grpc::Status st = RawUpload(stub_.get(), id, {{0, data}}, true, Sha256Hex("other"), &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("sha256 mismatch"), std::string::npos) << st.error_message();
  EXPECT_EQ(GetUploadCode(stub_.get(), id), grpc::StatusCode::NOT_FOUND);
  ExpectNothingLeft();
}

TEST_F(BadInputTest, ChunkOffsetGap) {
  const std::string data = ReadFileOrDie(TestDataPath("grid/bbaf2n.mpg"));
  const std::string id = StartRaw(stub_.get(), data.size());
  v1::UploadVideoResponse resp;
  grpc::Status st = RawUpload(stub_.get(), id,
                              {{0, data.substr(0, 1000)}, {2000, data.substr(2000, 1000)}},
                              false, "", &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("chunk offset gap: chunk starts at byte 2000 but 1000"),
            std::string::npos)
      << st.error_message();
  EXPECT_EQ(GetUploadCode(stub_.get(), id), grpc::StatusCode::NOT_FOUND);
  ExpectNothingLeft();
}

TEST_F(BadInputTest, StaleResumeOffsetKeepsTheSession) {
  const std::string data = ReadFileOrDie(TestDataPath("grid/bbaf2n.mpg"));
  const std::string id = StartRaw(stub_.get(), data.size());
  v1::UploadVideoResponse resp;
  ASSERT_TRUE(RawUpload(stub_.get(), id, {{0, data.substr(0, 1000)}}, false, "", &resp).ok());
  EXPECT_EQ(resp.committed_bytes(), 1000);
  grpc::Status st = RawUpload(stub_.get(), id, {{0, data.substr(0, 1000)}}, false, "", &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("stream starts at byte 0 but 1000 bytes are committed"),
            std::string::npos)
      << st.error_message();
  grpc::ClientContext ctx;
  v1::GetUploadRequest req;
  req.set_upload_id(id);
  v1::Upload up;
  ASSERT_TRUE(stub_->GetUpload(&ctx, req, &up).ok());
  EXPECT_EQ(up.committed_bytes(), 1000);
  // Resuming from the committed offset finishes the upload.
  ASSERT_TRUE(RawUpload(stub_.get(), id, {{1000, data.substr(1000)}}, true, Sha256Hex(data), &resp)
                  .ok());
  EXPECT_EQ(resp.video().sha256(), Sha256Hex(data));
  EXPECT_TRUE(server_.ObjectKeys("tenants/default/uploads/").empty());
}

TEST_F(BadInputTest, MoreBytesThanDeclared) {
  const std::string id = StartRaw(stub_.get(), 1000);
  v1::UploadVideoResponse resp;
  grpc::Status st = RawUpload(stub_.get(), id, {{0, std::string(1500, 'x')}}, false, "", &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("exceeds its declared size of 1000"), std::string::npos);
  ExpectNothingLeft();
}

TEST(BadInputLimitTest, UploadOverConfiguredLimit) {
  ServerOptions o;
  o.max_upload_bytes = 100000;
  TestServer server(o);
  auto client = server.NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));  // ~450 kB
  EXPECT_EQ(video.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(video.status().message().find("upload limit is 100000 bytes"), std::string::npos)
      << video.status();
  EXPECT_TRUE(server.ObjectKeys().empty());
}

TEST_F(BadInputTest, UnknownIdsAndHostileNames) {
  for (const std::string id : {"job_0000000000000000", "../../etc/passwd", ""}) {
    auto job = client_->GetJob(id);
    EXPECT_EQ(job.status().code(), absl::StatusCode::kNotFound) << id;
    EXPECT_NE(job.status().message().find("not found"), std::string::npos);
    EXPECT_EQ(client_->CancelJob(id).status().code(), absl::StatusCode::kNotFound);
    EXPECT_EQ(client_->Wait(id).status().code(), absl::StatusCode::kNotFound);
  }
  // Artifact names are looked up, never used as keys: '..' cannot escape the job.
  auto video = client_->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok());
  auto job = client_->CreateAvatar({video->video_id()}, v1::AvatarOptions());
  ASSERT_TRUE(job.ok());
  ASSERT_TRUE(client_->Wait(job->job_id()).ok());
  auto st = client_->Download(job->job_id(),
                              absl::StrCat("../../videos/", video->video_id(), "/source"),
                              tmp_.path() + "/x");
  EXPECT_EQ(st.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(st.message().find("has no artifact '../../videos/"), std::string::npos) << st;
  EXPECT_FALSE(std::filesystem::exists(tmp_.path() + "/x"));
  EXPECT_EQ(client_->DeleteVideo("vid_../../x").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(client_->DeleteAvatar("avt_0000000000000000").status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(BadInputTest, BadJobRequestsCreateNoJob) {
  auto none = client_->CreateAvatar({}, v1::AvatarOptions());
  EXPECT_EQ(none.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(none.status().message().find("at least one video_id"), std::string::npos);
  auto unknown = client_->CreateAvatar({"vid_0123456789abcdef"}, v1::AvatarOptions());
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(unknown.status().message().find("video 'vid_0123456789abcdef' not found"),
            std::string::npos);
  v1::AvatarOptions bad;
  bad.set_train_resolution(100);
  auto video = client_->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok());
  auto badres = client_->CreateAvatar({video->video_id()}, bad);
  EXPECT_EQ(badres.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(badres.status().message().find("train_resolution 100"), std::string::npos);
  v1::MotionOptions mo;
  mo.set_solver("magic");
  auto badsolver = client_->TrackMotion(video->video_id(), "", mo);
  EXPECT_EQ(badsolver.status().code(), absl::StatusCode::kInvalidArgument);
  v1::MotionOptions calib;
  calib.set_marker_calibration_renders(-5);
  auto badcalib = client_->TrackMotion(video->video_id(), "", calib);
  EXPECT_EQ(badcalib.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(badcalib.status().message().find("marker_calibration_renders must be -1 (off)"),
            std::string::npos)
      << badcalib.status();
  for (double w : {-0.5, 20000.0, std::nan("")}) {
    v1::MotionOptions irw;
    irw.set_solver("inverse-rendering");
    irw.set_inverse_rendering_landmark_weight(w);
    auto badirw = client_->TrackMotion(video->video_id(), "", irw);
    EXPECT_EQ(badirw.status().code(), absl::StatusCode::kInvalidArgument) << w;
    EXPECT_NE(badirw.status().message().find("inverse_rendering_landmark_weight must be -1 (off)"),
              std::string::npos)
        << badirw.status();
  }
  v1::MotionOptions precision;
  precision.set_regressor_precision("fp16");
  auto badprecision = client_->TrackMotion(video->video_id(), "", precision);
  EXPECT_EQ(badprecision.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(badprecision.status().message().find("regressor_precision must be"), std::string::npos)
      << badprecision.status();
  for (int n : {-2, 50, 20001}) {
    v1::MotionOptions labels;
    labels.set_label_model_renders(n);
    auto badlabels = client_->TrackMotion(video->video_id(), "", labels);
    EXPECT_EQ(badlabels.status().code(), absl::StatusCode::kInvalidArgument) << n;
    EXPECT_NE(badlabels.status().message().find("label_model_renders must be -1 (off)"),
              std::string::npos)
        << badlabels.status();
  }
  for (double f : {-0.5, 1.5, std::nan("")}) {
    v1::MotionOptions blend;
    blend.set_label_model_blend(f);
    auto badblend = client_->TrackMotion(video->video_id(), "", blend);
    EXPECT_EQ(badblend.status().code(), absl::StatusCode::kInvalidArgument) << f;
    EXPECT_NE(badblend.status().message().find("label_model_blend must be -1 (none)"),
              std::string::npos)
        << badblend.status();
  }
  auto badavatar = client_->TrackMotion(video->video_id(), "avt_0123456789abcdef", {});
  EXPECT_EQ(badavatar.status().code(), absl::StatusCode::kNotFound);
  auto jobs = client_->ListJobs();
  ASSERT_TRUE(jobs.ok());
  EXPECT_EQ(jobs->jobs_size(), 0);
  // Deleting the video removes its objects.
  auto deleted = client_->DeleteVideo(video->video_id());
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  EXPECT_EQ(*deleted, 1);
  ExpectNothingLeft();
}

}  // namespace
}  // namespace avatar::testing

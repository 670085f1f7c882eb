#include "services/coordinator/avatar_service_impl.h"

#include "absl/strings/str_cat.h"
#include "common/rpc/grpc_status.h"

namespace avatar {
namespace {

// Unwraps a StatusOr into *out or returns the converted error.
template <typename T, typename Out>
grpc::Status Reply(absl::StatusOr<T> result, Out* out) {
  if (!result.ok()) return ToGrpcStatus(result.status());
  *out = *std::move(result);
  return grpc::Status::OK;
}

}  // namespace

#define AVATAR_AUTHENTICATE(ctx, tenant)                      \
  auto tenant##_or = auth_.Authenticate(*(ctx));              \
  if (!tenant##_or.ok()) return ToGrpcStatus(tenant##_or.status()); \
  const std::string& tenant = *tenant##_or

grpc::Status AvatarServiceImpl::StartUpload(grpc::ServerContext* ctx,
                                            const v1::StartUploadRequest* req, v1::Upload* resp) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  return Reply(uploads_->StartUpload(tenant, *req), resp);
}

grpc::Status AvatarServiceImpl::UploadVideo(grpc::ServerContext* ctx,
                                            grpc::ServerReader<v1::UploadVideoRequest>* reader,
                                            v1::UploadVideoResponse* resp) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  return Reply(uploads_->Receive(tenant, [reader](v1::UploadVideoRequest* m) {
                 return reader->Read(m);
               }),
               resp);
}

grpc::Status AvatarServiceImpl::GetUpload(grpc::ServerContext* ctx, const v1::GetUploadRequest* req,
                                          v1::Upload* resp) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  return Reply(uploads_->GetUpload(tenant, req->upload_id()), resp);
}

grpc::Status AvatarServiceImpl::CreateAvatar(grpc::ServerContext* ctx,
                                             const v1::CreateAvatarRequest* req, v1::Job* resp) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  return Reply(coordinator_->CreateAvatar(tenant, *req), resp);
}

grpc::Status AvatarServiceImpl::TrackMotion(grpc::ServerContext* ctx,
                                            const v1::TrackMotionRequest* req, v1::Job* resp) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  return Reply(coordinator_->TrackMotion(tenant, *req), resp);
}

grpc::ServerUnaryReactor* AvatarServiceImpl::GetJob(grpc::CallbackServerContext* ctx,
                                                    const v1::GetJobRequest* req,
                                                    v1::Job* resp) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  auto tenant = auth_.Authenticate(*ctx);
  reactor->Finish(tenant.ok() ? Reply(coordinator_->GetJob(*tenant, req->job_id()), resp)
                              : ToGrpcStatus(tenant.status()));
  return reactor;
}

grpc::Status AvatarServiceImpl::WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req,
                                         grpc::ServerWriter<v1::Job>* writer) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  // version 0 makes the first wait return the current state at once.
  int64_t version = 0;
  while (!ctx->IsCancelled()) {
    const int64_t seen = version;
    auto job = coordinator_->WaitForChange(tenant, req->job_id(), &version, absl::Seconds(1));
    if (!job.ok()) return ToGrpcStatus(job.status());
    const bool finished = job->state() == v1::SUCCEEDED || job->state() == v1::FAILED ||
                          job->state() == v1::CANCELLED;
    if (version != seen || finished) {
      if (!writer->Write(*job)) return grpc::Status::OK;  // client went away
    }
    if (finished) return grpc::Status::OK;
    if (coordinator_->shutting_down()) {
      return grpc::Status(grpc::StatusCode::UNAVAILABLE, "server shutting down; watch again");
    }
  }
  return grpc::Status(grpc::StatusCode::CANCELLED, "watch cancelled");
}

grpc::Status AvatarServiceImpl::CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req,
                                          v1::Job* resp) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  return Reply(coordinator_->CancelJob(tenant, req->job_id()), resp);
}

grpc::Status AvatarServiceImpl::ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req,
                                         v1::ListJobsResponse* resp) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  return Reply(coordinator_->ListJobs(tenant, *req), resp);
}

grpc::Status AvatarServiceImpl::DownloadArtifact(
    grpc::ServerContext* ctx, const v1::DownloadArtifactRequest* req,
    grpc::ServerWriter<v1::DownloadArtifactResponse>* writer) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  auto handle = coordinator_->GetArtifact(tenant, req->job_id(), req->artifact_name());
  if (!handle.ok()) return ToGrpcStatus(handle.status());
  if (req->offset() < 0 || req->offset() > handle->info.size) {
    return grpc::Status(grpc::StatusCode::OUT_OF_RANGE,
                        absl::StrCat("offset ", req->offset(), " is outside the artifact's ",
                                     handle->info.size, " bytes"));
  }
  auto reader = objects_->NewReader(handle->key, ByteRange{req->offset(), -1});
  if (!reader.ok()) return ToGrpcStatus(reader.status());
  v1::DownloadArtifactResponse msg;
  msg.set_total_size(handle->info.size);
  msg.set_sha256(handle->info.sha256);
  int64_t offset = req->offset();
  std::string buf;
  do {
    if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "download cancelled");
    absl::Status st = (*reader)->Read(1 << 20, &buf);
    if (!st.ok()) return ToGrpcStatus(st);
    msg.set_offset(offset);
    msg.set_data(buf);
    offset += buf.size();
    // An empty artifact still gets one message, so the client learns size and sha256.
    if (!writer->Write(msg)) return grpc::Status::OK;
  } while (!buf.empty() && offset < handle->info.size);
  return grpc::Status::OK;
}

grpc::Status AvatarServiceImpl::DeleteVideo(grpc::ServerContext* ctx,
                                            const v1::DeleteVideoRequest* req,
                                            v1::DeleteResponse* resp) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  auto n = uploads_->DeleteVideo(tenant, req->video_id());
  if (!n.ok()) return ToGrpcStatus(n.status());
  resp->set_objects_deleted(*n);
  return grpc::Status::OK;
}

grpc::Status AvatarServiceImpl::DeleteAvatar(grpc::ServerContext* ctx,
                                             const v1::DeleteAvatarRequest* req,
                                             v1::DeleteResponse* resp) {
  AVATAR_AUTHENTICATE(ctx, tenant);
  auto n = coordinator_->DeleteAvatar(tenant, req->avatar_id());
  if (!n.ok()) return ToGrpcStatus(n.status());
  resp->set_objects_deleted(*n);
  return grpc::Status::OK;
}

}  // namespace avatar

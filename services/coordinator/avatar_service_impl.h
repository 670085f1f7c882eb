// gRPC handlers of the public AvatarService: authenticate, call the Coordinator or
// UploadManager, convert the Status once at the edge.
#ifndef AVATAR_SERVICES_COORDINATOR_AVATAR_SERVICE_IMPL_H_
#define AVATAR_SERVICES_COORDINATOR_AVATAR_SERVICE_IMPL_H_

#include "avatar/v1/avatar_service.grpc.pb.h"
#include "common/rpc/auth.h"
#include "services/coordinator/coordinator.h"
#include "services/coordinator/uploads.h"

namespace avatar {

// GetJob, the call clients poll, runs on the callback API: it answers from the
// coordinator's in-memory job cache on gRPC's own polling thread, without the sync server's
// hand-off to a worker thread. Every other method blocks (store I/O, streams) and stays sync.
class AvatarServiceImpl final : public v1::AvatarService::WithCallbackMethod_GetJob<
                                    v1::AvatarService::Service> {
 public:
  AvatarServiceImpl(Coordinator* coordinator, UploadManager* uploads, ObjectStore* objects,
                    TokenAuthenticator auth)
      : coordinator_(coordinator), uploads_(uploads), objects_(objects), auth_(std::move(auth)) {}

  grpc::Status StartUpload(grpc::ServerContext* ctx, const v1::StartUploadRequest* req,
                           v1::Upload* resp) override;
  grpc::Status UploadVideo(grpc::ServerContext* ctx,
                           grpc::ServerReader<v1::UploadVideoRequest>* reader,
                           v1::UploadVideoResponse* resp) override;
  grpc::Status GetUpload(grpc::ServerContext* ctx, const v1::GetUploadRequest* req,
                         v1::Upload* resp) override;
  grpc::Status CreateAvatar(grpc::ServerContext* ctx, const v1::CreateAvatarRequest* req,
                            v1::Job* resp) override;
  grpc::Status TrackMotion(grpc::ServerContext* ctx, const v1::TrackMotionRequest* req,
                           v1::Job* resp) override;
  grpc::ServerUnaryReactor* GetJob(grpc::CallbackServerContext* ctx,
                                   const v1::GetJobRequest* req, v1::Job* resp) override;
  grpc::Status WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req,
                        grpc::ServerWriter<v1::Job>* writer) override;
  grpc::Status CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req,
                         v1::Job* resp) override;
  grpc::Status ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req,
                        v1::ListJobsResponse* resp) override;
  grpc::Status DownloadArtifact(grpc::ServerContext* ctx, const v1::DownloadArtifactRequest* req,
                                grpc::ServerWriter<v1::DownloadArtifactResponse>* writer) override;
  grpc::Status DeleteVideo(grpc::ServerContext* ctx, const v1::DeleteVideoRequest* req,
                           v1::DeleteResponse* resp) override;
  grpc::Status DeleteAvatar(grpc::ServerContext* ctx, const v1::DeleteAvatarRequest* req,
                            v1::DeleteResponse* resp) override;

 private:
  Coordinator* coordinator_;
  UploadManager* uploads_;
  ObjectStore* objects_;
  TokenAuthenticator auth_;
};

}  // namespace avatar

#endif  // AVATAR_SERVICES_COORDINATOR_AVATAR_SERVICE_IMPL_H_

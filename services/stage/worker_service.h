// gRPC adapter from a StageRegistry to one of the worker services (IngestionService,
// TrainingService, AppearanceService, MotionService): runs the requested stage in the
// handler thread, streams its progress, and cancels it when the caller goes away.
#ifndef AVATAR_SERVICES_STAGE_WORKER_SERVICE_H_
#define AVATAR_SERVICES_STAGE_WORKER_SERVICE_H_

#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "avatar/v1/worker.grpc.pb.h"
#include "common/rpc/auth.h"
#include "common/objstore/object_store.h"
#include "services/stage/stage.h"

namespace avatar {

struct WorkerOptions {
  // Parent of per-run scratch directories.
  std::string scratch_root = "/tmp";
  // Minimum seconds between streamed progress messages.
  double progress_interval_s = 0.2;
  // Non-empty: callers must send "authorization: Bearer <internal_token>".
  std::string internal_token;
};

// Runs one stage for one RPC; shared by every worker service type.
grpc::Status RunStageRpc(const StageRegistry& registry, ObjectStore* store,
                         const WorkerOptions& options, grpc::ServerContext* context,
                         const v1::StageRequest* request,
                         grpc::ServerWriter<v1::StageUpdate>* writer);

void ListStagesRpc(const StageRegistry& registry, v1::ListStagesResponse* response);

template <typename ServiceT>
class StageWorkerService final : public ServiceT::Service {
 public:
  StageWorkerService(std::unique_ptr<StageRegistry> registry, ObjectStore* store,
                     WorkerOptions options)
      : registry_(std::move(registry)), store_(store), options_(std::move(options)) {}

  grpc::Status RunStage(grpc::ServerContext* context, const v1::StageRequest* request,
                        grpc::ServerWriter<v1::StageUpdate>* writer) override {
    return RunStageRpc(*registry_, store_, options_, context, request, writer);
  }
  grpc::Status ListStages(grpc::ServerContext* context, const v1::ListStagesRequest*,
                          v1::ListStagesResponse* response) override {
    if (grpc::Status st = CheckInternalToken(*context, options_.internal_token); !st.ok()) return st;
    ListStagesRpc(*registry_, response);
    return grpc::Status::OK;
  }

 private:
  std::unique_ptr<StageRegistry> registry_;
  ObjectStore* store_;
  WorkerOptions options_;
};

}  // namespace avatar

#endif  // AVATAR_SERVICES_STAGE_WORKER_SERVICE_H_

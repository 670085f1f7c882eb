// Dispatches stages to worker services over gRPC channels (in-process or remote alike):
// a concurrency limit per worker type, a per-stage deadline, retries with exponential
// backoff on UNAVAILABLE, and cancellation forwarded to the worker.
#ifndef AVATAR_SERVICES_COORDINATOR_WORKER_POOL_H_
#define AVATAR_SERVICES_COORDINATOR_WORKER_POOL_H_

#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "avatar/v1/worker.pb.h"
#include "common/util/cancel.h"
#include "services/coordinator/job_graph.h"

namespace avatar {

struct WorkerPoolOptions {
  // Stages of one worker type running at once on this coordinator's workers.
  std::array<int, kNumWorkerTypes> concurrency = {2, 1, 1, 1};
  // Deadline of one dispatch; 0 disables.
  double stage_deadline_s = 3 * 3600;
  // Dispatches of a stage before UNAVAILABLE becomes final.
  int max_attempts = 4;
  // First retry delay; doubles each retry.
  double retry_backoff_s = 0.5;
  // Sent as "authorization: Bearer <token>" to workers when non-empty.
  std::string internal_token;
};

class WorkerPool {
 public:
  explicit WorkerPool(WorkerPoolOptions options);

  void SetChannel(WorkerType type, std::shared_ptr<grpc::Channel> channel);

  // Stage names the worker of `type` implements (asked once, then cached).
  absl::StatusOr<std::vector<std::string>> ListStages(WorkerType type);

  // Runs one stage to completion and returns its final (done) update. Blocks for a free
  // slot of `type`; `cancel` (polled every 50 ms) aborts waiting or cancels the RPC.
  // `on_update` sees progress; `on_attempt` is told each dispatch's attempt number.
  absl::StatusOr<v1::StageUpdate> Run(WorkerType type, v1::StageRequest request,
                                      const CancelToken* cancel,
                                      const std::function<void(const v1::StageUpdate&)>& on_update,
                                      const std::function<void(int)>& on_attempt);

 private:
  struct Slot {
    absl::Mutex mu;
    int in_use = 0;
    std::shared_ptr<grpc::Channel> channel;
    bool stages_known = false;
    std::vector<std::string> stages;
  };
  absl::StatusOr<v1::StageUpdate> RunOnce(WorkerType type, const v1::StageRequest& request,
                                          const CancelToken* cancel,
                                          const std::function<void(const v1::StageUpdate&)>& on_update);

  WorkerPoolOptions options_;
  std::array<Slot, kNumWorkerTypes> slots_;
};

}  // namespace avatar

#endif  // AVATAR_SERVICES_COORDINATOR_WORKER_POOL_H_

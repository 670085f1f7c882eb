#include "services/stage/worker_service.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/rpc/auth.h"
#include "common/rpc/grpc_status.h"
#include "common/util/ids.h"

namespace avatar {

grpc::Status RunStageRpc(const StageRegistry& registry, ObjectStore* store,
                         const WorkerOptions& options, grpc::ServerContext* context,
                         const v1::StageRequest* request,
                         grpc::ServerWriter<v1::StageUpdate>* writer) {
  if (grpc::Status st = CheckInternalToken(*context, options.internal_token); !st.ok()) return st;
  Stage* stage = registry.Find(request->stage());
  if (stage == nullptr) {
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                        absl::StrCat("stage '", request->stage(), "' not available in this build"));
  }
  if (request->output_prefix().empty() || request->output_prefix().back() != '/') {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "output_prefix must be a non-empty prefix ending in '/'");
  }

  // Cancellation: the caller cancelling the RPC (or its deadline passing, or the server
  // shutting down) trips the token; stages poll it.
  CancelToken cancel;
  std::mutex mu;
  std::condition_variable cv;
  bool finished = false;
  std::thread watcher([&] {
    std::unique_lock<std::mutex> lock(mu);
    while (!finished) {
      if (context->IsCancelled()) {
        cancel.Cancel();
        break;
      }
      cv.wait_for(lock, std::chrono::milliseconds(50));
    }
  });

  std::error_code ec;
  std::filesystem::path scratch =
      std::filesystem::path(options.scratch_root) / NewId(absl::StrCat("stage-", request->stage()));
  std::filesystem::create_directories(scratch, ec);

  std::mutex write_mu;
  absl::Time last_write = absl::InfinitePast();
  StageContext ctx;
  ctx.request = request;
  ctx.store = store;
  ctx.scratch_dir = scratch.string();
  ctx.cancel = &cancel;
  ctx.progress = [&](double fraction, const std::string& message, double eta_s) {
    std::lock_guard<std::mutex> lock(write_mu);
    absl::Time now = absl::Now();
    if (now - last_write < absl::Seconds(options.progress_interval_s)) return;
    last_write = now;
    v1::StageUpdate update;
    update.set_fraction_done(fraction);
    update.set_message(message);
    update.set_eta_seconds(eta_s);
    writer->Write(update);
  };

  absl::StatusOr<StageResult> result;
  try {
    result = stage->Run(ctx);
  } catch (const std::exception& e) {
    result = absl::InternalError(absl::StrCat("stage '", request->stage(), "' threw: ", e.what()));
  }
  {
    std::lock_guard<std::mutex> lock(mu);
    finished = true;
  }
  cv.notify_all();
  watcher.join();
  std::filesystem::remove_all(scratch, ec);

  if (!result.ok()) {
    if (cancel.cancelled() && result.status().code() != absl::StatusCode::kCancelled) {
      return grpc::Status(grpc::StatusCode::CANCELLED, "stage cancelled");
    }
    return ToGrpcStatus(result.status());
  }
  v1::StageUpdate done;
  done.set_done(true);
  done.set_fraction_done(1.0);
  done.set_message(absl::StrCat(request->stage(), " done"));
  done.set_eta_seconds(0);
  for (const auto& [k, v] : result->outputs) (*done.mutable_outputs())[k] = v;
  for (const auto& a : result->artifacts) *done.add_artifacts() = a;
  std::lock_guard<std::mutex> lock(write_mu);
  if (!writer->Write(done)) {
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "caller went away before the result");
  }
  return grpc::Status::OK;
}

void ListStagesRpc(const StageRegistry& registry, v1::ListStagesResponse* response) {
  for (const auto& name : registry.Names()) response->add_stages(name);
}

}  // namespace avatar

#include "services/coordinator/worker_pool.h"

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "avatar/v1/worker.grpc.pb.h"
#include "common/rpc/grpc_status.h"

namespace avatar {
namespace {

// The four worker services share one method shape; these templates give one code path.
template <typename Svc>
std::unique_ptr<grpc::ClientReader<v1::StageUpdate>> StartRun(grpc::Channel* ch,
                                                              grpc::ClientContext* ctx,
                                                              const v1::StageRequest& req) {
  auto stub = Svc::NewStub(std::shared_ptr<grpc::Channel>(ch, [](grpc::Channel*) {}));
  return stub->RunStage(ctx, req);
}

template <typename Svc>
grpc::Status CallList(grpc::Channel* ch, grpc::ClientContext* ctx, v1::ListStagesResponse* resp) {
  auto stub = Svc::NewStub(std::shared_ptr<grpc::Channel>(ch, [](grpc::Channel*) {}));
  return stub->ListStages(ctx, v1::ListStagesRequest(), resp);
}

std::unique_ptr<grpc::ClientReader<v1::StageUpdate>> StartRunOf(WorkerType type, grpc::Channel* ch,
                                                                 grpc::ClientContext* ctx,
                                                                 const v1::StageRequest& req) {
  switch (type) {
    case WorkerType::kIngestion: return StartRun<v1::IngestionService>(ch, ctx, req);
    case WorkerType::kTraining: return StartRun<v1::TrainingService>(ch, ctx, req);
    case WorkerType::kAppearance: return StartRun<v1::AppearanceService>(ch, ctx, req);
    case WorkerType::kMotion: return StartRun<v1::MotionService>(ch, ctx, req);
  }
  return nullptr;
}

grpc::Status ListOf(WorkerType type, grpc::Channel* ch, grpc::ClientContext* ctx,
                    v1::ListStagesResponse* resp) {
  switch (type) {
    case WorkerType::kIngestion: return CallList<v1::IngestionService>(ch, ctx, resp);
    case WorkerType::kTraining: return CallList<v1::TrainingService>(ch, ctx, resp);
    case WorkerType::kAppearance: return CallList<v1::AppearanceService>(ch, ctx, resp);
    case WorkerType::kMotion: return CallList<v1::MotionService>(ch, ctx, resp);
  }
  return grpc::Status(grpc::StatusCode::INTERNAL, "bad worker type");
}

}  // namespace

WorkerPool::WorkerPool(WorkerPoolOptions options) : options_(std::move(options)) {}

void WorkerPool::SetChannel(WorkerType type, std::shared_ptr<grpc::Channel> channel) {
  Slot& slot = slots_[static_cast<int>(type)];
  absl::MutexLock lock(&slot.mu);
  slot.channel = std::move(channel);
  slot.stages_known = false;
}

absl::StatusOr<std::vector<std::string>> WorkerPool::ListStages(WorkerType type) {
  Slot& slot = slots_[static_cast<int>(type)];
  std::shared_ptr<grpc::Channel> channel;
  {
    absl::MutexLock lock(&slot.mu);
    if (slot.stages_known) return slot.stages;
    channel = slot.channel;
  }
  if (channel == nullptr) {
    return absl::UnavailableError(
        absl::StrCat("no ", WorkerTypeName(type), " worker configured"));
  }
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  if (!options_.internal_token.empty()) {
    ctx.AddMetadata("authorization", "Bearer " + options_.internal_token);
  }
  v1::ListStagesResponse resp;
  grpc::Status st = ListOf(type, channel.get(), &ctx, &resp);
  if (!st.ok()) {
    return absl::Status(static_cast<absl::StatusCode>(st.error_code()),
                        absl::StrCat(WorkerTypeName(type), " worker: ", st.error_message()));
  }
  absl::MutexLock lock(&slot.mu);
  slot.stages.assign(resp.stages().begin(), resp.stages().end());
  slot.stages_known = true;
  return slot.stages;
}

absl::StatusOr<v1::StageUpdate> WorkerPool::Run(
    WorkerType type, v1::StageRequest request, const CancelToken* cancel,
    const std::function<void(const v1::StageUpdate&)>& on_update,
    const std::function<void(int)>& on_attempt) {
  Slot& slot = slots_[static_cast<int>(type)];
  const int limit = std::max(1, options_.concurrency[static_cast<int>(type)]);
  // Acquire a slot, giving up promptly on cancellation.
  {
    absl::MutexLock lock(&slot.mu);
    auto free_or_cancelled = [&] {
      return slot.in_use < limit || (cancel != nullptr && cancel->cancelled());
    };
    while (!free_or_cancelled()) {
      slot.mu.AwaitWithTimeout(absl::Condition(&free_or_cancelled), absl::Milliseconds(50));
    }
    if (cancel != nullptr && cancel->cancelled()) return absl::CancelledError("job cancelled");
    ++slot.in_use;
  }
  auto release = [&] {
    absl::MutexLock lock(&slot.mu);
    --slot.in_use;
  };

  absl::Duration backoff = absl::Seconds(options_.retry_backoff_s);
  absl::StatusOr<v1::StageUpdate> result = absl::UnavailableError("not attempted");
  const int first_attempt = std::max(1, request.attempt());
  for (int i = 0; i < options_.max_attempts; ++i) {
    request.set_attempt(first_attempt + i);
    if (on_attempt) on_attempt(request.attempt());
    result = RunOnce(type, request, cancel, on_update);
    if (result.ok() || result.status().code() != absl::StatusCode::kUnavailable) break;
    if (i + 1 == options_.max_attempts) break;
    // Back off, waking early on cancellation.
    absl::Time until = absl::Now() + backoff;
    while (absl::Now() < until) {
      if (cancel != nullptr && cancel->cancelled()) {
        release();
        return absl::CancelledError("job cancelled");
      }
      absl::SleepFor(absl::Milliseconds(20));
    }
    backoff *= 2;
  }
  release();
  if (!result.ok() && result.status().code() == absl::StatusCode::kUnavailable) {
    return absl::UnavailableError(absl::StrCat(WorkerTypeName(type), " worker unavailable after ",
                                               options_.max_attempts,
                                               " attempts: ", result.status().message()));
  }
  return result;
}

absl::StatusOr<v1::StageUpdate> WorkerPool::RunOnce(
    WorkerType type, const v1::StageRequest& request, const CancelToken* cancel,
    const std::function<void(const v1::StageUpdate&)>& on_update) {
  std::shared_ptr<grpc::Channel> channel;
  {
    Slot& slot = slots_[static_cast<int>(type)];
    absl::MutexLock lock(&slot.mu);
    channel = slot.channel;
  }
  if (channel == nullptr) {
    return absl::UnavailableError(absl::StrCat("no ", WorkerTypeName(type), " worker configured"));
  }
  grpc::ClientContext ctx;
  if (!options_.internal_token.empty()) {
    ctx.AddMetadata("authorization", "Bearer " + options_.internal_token);
  }
  if (options_.stage_deadline_s > 0) {
    ctx.set_deadline(std::chrono::system_clock::now() +
                     std::chrono::milliseconds(static_cast<int64_t>(options_.stage_deadline_s * 1e3)));
  }
  // Forward cancellation: TryCancel makes the worker's ServerContext report IsCancelled.
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  std::thread watcher([&] {
    std::unique_lock<std::mutex> lock(mu);
    while (!done) {
      if (cancel != nullptr && cancel->cancelled()) {
        ctx.TryCancel();
        break;
      }
      cv.wait_for(lock, std::chrono::milliseconds(50));
    }
  });
  auto reader = StartRunOf(type, channel.get(), &ctx, request);
  v1::StageUpdate update, final_update;
  bool got_final = false;
  while (reader->Read(&update)) {
    if (update.done()) {
      final_update = update;
      got_final = true;
    } else if (on_update) {
      on_update(update);
    }
  }
  grpc::Status st = reader->Finish();
  {
    std::lock_guard<std::mutex> lock(mu);
    done = true;
  }
  cv.notify_all();
  watcher.join();
  if (cancel != nullptr && cancel->cancelled()) return absl::CancelledError("job cancelled");
  if (!st.ok()) {
    if (st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
      return absl::DeadlineExceededError(absl::StrCat("stage '", request.stage(),
                                                      "' exceeded its deadline of ",
                                                      options_.stage_deadline_s, " s"));
    }
    return FromGrpcStatus(st);
  }
  if (!got_final) {
    return absl::UnavailableError(
        absl::StrCat("stage '", request.stage(), "' ended without a result"));
  }
  return final_update;
}

}  // namespace avatar

// AvatarClient: channel set-up, unary calls with retry, and Wait (WatchJob with reconnect).
// Uploads and downloads live in transfer.cc.
#include "clients/cpp/avatar_client.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "clients/cpp/client_internal.h"
#include "common/rpc/grpc_status.h"
#include "common/util/status_macros.h"

namespace avatar {

namespace {

// The server accepts 4 MiB messages; leave room for the other fields and framing.
constexpr int64_t kMaxChunkBytes = (int64_t{4} << 20) - 1024;
// Longest server-streamed message the client accepts (the server sends chunks <= 4 MiB).
constexpr int kMaxReceiveMessageBytes = 16 << 20;
// Keepalive pings find a dead peer on long streams (WatchJob can be quiet for minutes).
// gRPC servers by default reject pings more often than every 5 minutes without data.
constexpr int kKeepaliveTimeMs = 6 * 60 * 1000;
constexpr int kKeepaliveTimeoutMs = 20 * 1000;

absl::StatusOr<std::string> ReadWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open '", path, "'"));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

namespace client_internal {

bool IsRetryable(const absl::Status& status) {
  return status.code() == absl::StatusCode::kUnavailable ||
         status.code() == absl::StatusCode::kDeadlineExceeded;
}

}  // namespace client_internal

absl::Status ClientOptions::Validate() const {
  if (server.empty()) return absl::InvalidArgumentError("ClientOptions.server is empty");
  if (chunk_bytes <= 0 || chunk_bytes > kMaxChunkBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("ClientOptions.chunk_bytes must be in [1, ", kMaxChunkBytes, "], got ",
                     chunk_bytes));
  }
  if (max_retries < 0) return absl::InvalidArgumentError("ClientOptions.max_retries < 0");
  if (!(initial_backoff_s >= 0) || !(max_backoff_s >= initial_backoff_s)) {
    return absl::InvalidArgumentError(
        "ClientOptions backoff: need 0 <= initial_backoff_s <= max_backoff_s");
  }
  if (!(rpc_timeout_s > 0)) return absl::InvalidArgumentError("ClientOptions.rpc_timeout_s <= 0");
  if (test_abort_after_bytes < 0) {
    return absl::InvalidArgumentError("ClientOptions.test_abort_after_bytes < 0");
  }
  if (!tls && !tls_ca_file.empty()) {
    return absl::InvalidArgumentError("ClientOptions.tls_ca_file is set but tls is false");
  }
  return absl::OkStatus();
}

bool IsTerminal(v1::JobState state) {
  return state == v1::SUCCEEDED || state == v1::FAILED || state == v1::CANCELLED;
}

absl::StatusOr<std::unique_ptr<AvatarClient>> AvatarClient::Connect(
    const ClientOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  std::shared_ptr<grpc::ChannelCredentials> creds;
  if (options.tls) {
    grpc::SslCredentialsOptions ssl;
    if (!options.tls_ca_file.empty()) {
      auto pem = ReadWholeFile(options.tls_ca_file);
      if (!pem.ok()) return Annotate(pem.status(), "tls_ca_file");
      ssl.pem_root_certs = *std::move(pem);
    }
    creds = grpc::SslCredentials(ssl);
  } else {
    creds = grpc::InsecureChannelCredentials();
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxReceiveMessageBytes);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, kKeepaliveTimeMs);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, kKeepaliveTimeoutMs);
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  auto channel = grpc::CreateCustomChannel(options.server, creds, args);
  return std::make_unique<AvatarClient>(std::move(channel), options);
}

AvatarClient::AvatarClient(std::shared_ptr<grpc::Channel> channel, ClientOptions options)
    : options_(std::move(options)),
      channel_(std::move(channel)),
      stub_(v1::AvatarService::NewStub(channel_)) {}

std::unique_ptr<grpc::ClientContext> AvatarClient::NewContext(double timeout_s) const {
  auto context = std::make_unique<grpc::ClientContext>();
  if (!options_.token.empty()) {
    context->AddMetadata("authorization", "Bearer " + options_.token);
  }
  if (timeout_s > 0) {
    context->set_deadline(std::chrono::system_clock::now() +
                          std::chrono::microseconds(static_cast<int64_t>(timeout_s * 1e6)));
  }
  return context;
}

void AvatarClient::Backoff(int attempt) const {
  double delay_s = options_.initial_backoff_s * std::pow(2.0, std::min(attempt, 30));
  delay_s = std::min(delay_s, options_.max_backoff_s);
  // Jitter keeps many clients that lost the same server from reconnecting in lockstep.
  thread_local std::mt19937 rng{std::random_device{}()};
  delay_s *= std::uniform_real_distribution<double>(0.8, 1.2)(rng);
  std::this_thread::sleep_for(std::chrono::microseconds(static_cast<int64_t>(delay_s * 1e6)));
}

absl::StatusOr<v1::Upload> AvatarClient::GetUpload(const std::string& upload_id) {
  v1::GetUploadRequest request;
  request.set_upload_id(upload_id);
  return Unary<v1::Upload>(true, [&](grpc::ClientContext* c, v1::Upload* r) {
    return stub_->GetUpload(c, request, r);
  });
}

absl::StatusOr<v1::Job> AvatarClient::CreateAvatar(const std::vector<std::string>& video_ids,
                                                   const v1::AvatarOptions& options,
                                                   const std::string& idempotency_key) {
  v1::CreateAvatarRequest request;
  for (const auto& id : video_ids) request.add_video_ids(id);
  *request.mutable_options() = options;
  request.set_idempotency_key(idempotency_key);
  // Only a keyed request is safe to repeat: the server returns the first job for it.
  return Unary<v1::Job>(!idempotency_key.empty(), [&](grpc::ClientContext* c, v1::Job* r) {
    return stub_->CreateAvatar(c, request, r);
  });
}

absl::StatusOr<v1::Job> AvatarClient::TrackMotion(const std::string& video_id,
                                                  const std::string& avatar_id,
                                                  const v1::MotionOptions& options,
                                                  const std::string& idempotency_key) {
  v1::TrackMotionRequest request;
  request.set_video_id(video_id);
  request.set_avatar_id(avatar_id);
  *request.mutable_options() = options;
  request.set_idempotency_key(idempotency_key);
  return Unary<v1::Job>(!idempotency_key.empty(), [&](grpc::ClientContext* c, v1::Job* r) {
    return stub_->TrackMotion(c, request, r);
  });
}

absl::StatusOr<v1::Job> AvatarClient::GetJob(const std::string& job_id) {
  v1::GetJobRequest request;
  request.set_job_id(job_id);
  return Unary<v1::Job>(true, [&](grpc::ClientContext* c, v1::Job* r) {
    return stub_->GetJob(c, request, r);
  });
}

absl::StatusOr<v1::ListJobsResponse> AvatarClient::ListJobs(int page_size,
                                                            const std::string& page_token) {
  v1::ListJobsRequest request;
  request.set_page_size(page_size);
  request.set_page_token(page_token);
  return Unary<v1::ListJobsResponse>(
      true, [&](grpc::ClientContext* c, v1::ListJobsResponse* r) {
        return stub_->ListJobs(c, request, r);
      });
}

absl::StatusOr<std::vector<v1::Job>> AvatarClient::ListAllJobs(int max_jobs) {
  std::vector<v1::Job> jobs;
  std::string token;
  do {
    int page_size = 0;
    if (max_jobs > 0) page_size = std::min(1000, max_jobs - static_cast<int>(jobs.size()));
    ASSIGN_OR_RETURN(v1::ListJobsResponse page, ListJobs(page_size, token));
    for (auto& job : *page.mutable_jobs()) jobs.push_back(std::move(job));
    token = page.next_page_token();
  } while (!token.empty() && (max_jobs <= 0 || static_cast<int>(jobs.size()) < max_jobs));
  if (max_jobs > 0 && static_cast<int>(jobs.size()) > max_jobs) jobs.resize(max_jobs);
  return jobs;
}

absl::StatusOr<v1::Job> AvatarClient::CancelJob(const std::string& job_id) {
  v1::CancelJobRequest request;
  request.set_job_id(job_id);
  // Cancelling twice is harmless, so a lost reply can be retried.
  return Unary<v1::Job>(true, [&](grpc::ClientContext* c, v1::Job* r) {
    return stub_->CancelJob(c, request, r);
  });
}

absl::StatusOr<int64_t> AvatarClient::DeleteVideo(const std::string& video_id) {
  v1::DeleteVideoRequest request;
  request.set_video_id(video_id);
  // Not retried: a repeat after a lost reply would answer NOT_FOUND for a delete that worked.
  ASSIGN_OR_RETURN(v1::DeleteResponse response,
                   Unary<v1::DeleteResponse>(false, [&](grpc::ClientContext* c,
                                                        v1::DeleteResponse* r) {
                     return stub_->DeleteVideo(c, request, r);
                   }));
  return response.objects_deleted();
}

absl::StatusOr<int64_t> AvatarClient::DeleteAvatar(const std::string& avatar_id) {
  v1::DeleteAvatarRequest request;
  request.set_avatar_id(avatar_id);
  ASSIGN_OR_RETURN(v1::DeleteResponse response,
                   Unary<v1::DeleteResponse>(false, [&](grpc::ClientContext* c,
                                                        v1::DeleteResponse* r) {
                     return stub_->DeleteAvatar(c, request, r);
                   }));
  return response.objects_deleted();
}

absl::StatusOr<v1::Job> AvatarClient::Wait(const std::string& job_id,
                                           const JobUpdateFn& on_update) {
  return WatchUntil(job_id, [](const v1::Job&) { return false; }, on_update);
}

absl::StatusOr<v1::Job> AvatarClient::WatchUntil(
    const std::string& job_id, const std::function<bool(const v1::Job&)>& done,
    const JobUpdateFn& on_update) {
  v1::WatchJobRequest request;
  request.set_job_id(job_id);
  int failures = 0;
  for (;;) {
    auto context = NewContext(0);
    auto reader = stub_->WatchJob(context.get(), request);
    v1::Job job;
    v1::Job last;
    bool have_last = false;
    bool stop = false;
    while (reader->Read(&job)) {
      failures = 0;  // The stream works: only consecutive failed reconnects count.
      last = job;
      have_last = true;
      if (on_update) on_update(job);
      if (IsTerminal(job.state()) || done(job)) {
        stop = true;
        break;
      }
    }
    if (stop) {
      context->TryCancel();  // Not interested in further updates.
      reader->Finish().ok();
      return last;
    }
    absl::Status status = FromGrpcStatus(reader->Finish());
    if (status.ok()) {
      if (have_last && IsTerminal(last.state())) return last;
      // The stream ended early (e.g. the server is draining): ask directly, else re-watch.
      auto current = GetJob(job_id);
      if (!current.ok()) return current.status();
      if (IsTerminal(current->state())) {
        if (on_update) on_update(*current);
        return current;
      }
      status = absl::UnavailableError("WatchJob stream ended before the job finished");
    }
    if (!client_internal::IsRetryable(status)) return status;
    if (failures >= options_.max_retries) {
      return Annotate(status, absl::StrCat("WatchJob ", job_id, ": gave up after ", failures,
                                           " reconnects"));
    }
    Backoff(failures++);
  }
}

}  // namespace avatar

// C++ SDK for the public AvatarService: resumable uploads and downloads, job creation, and
// watching a job to completion with reconnects. Every call returns absl::Status; gRPC codes
// and messages pass through unchanged (one conversion, common/rpc FromGrpcStatus).
#ifndef AVATAR_CLIENTS_CPP_AVATAR_CLIENT_H_
#define AVATAR_CLIENTS_CPP_AVATAR_CLIENT_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "avatar/v1/avatar_service.grpc.pb.h"

namespace avatar {

struct ClientOptions {
  // "host:port" of the coordinator's public service. Required.
  std::string server;
  // Bearer token sent as `authorization: Bearer <token>` on every call; empty sends none.
  std::string token;
  // TLS with the CA bundle in tls_ca_file (empty: the system roots).
  bool tls = false;
  std::string tls_ca_file;
  // Bytes per UploadVideo message (1 MiB; the server accepts at most 4 MiB).
  int64_t chunk_bytes = int64_t{1} << 20;
  // Consecutive retryable failures (UNAVAILABLE, DEADLINE_EXCEEDED, dropped stream) a call
  // survives before giving up; any progress made resets the count.
  int max_retries = 8;
  // Backoff before retry n is initial_backoff_s * 2^n, capped at max_backoff_s, +-20% jitter.
  double initial_backoff_s = 0.2;
  double max_backoff_s = 10.0;
  // Deadline of each unary RPC in seconds. Streams (upload, download, watch) have none:
  // they can legitimately run for hours; dead peers are found by keepalive pings.
  double rpc_timeout_s = 60.0;
  // Test hook: when > 0, Upload/ResumeUpload/Download cancel their stream once this many
  // bytes have been sent or received in the call (once per call), as a dropped connection
  // would. Uploads break after the chunk that reaches the count; downloads keep exactly
  // this many bytes of the chunk that crosses it (so even a one-message artifact breaks
  // mid-way). With test_abort_is_final the call then returns ABORTED (message names the
  // upload id) instead of resuming by itself.
  int64_t test_abort_after_bytes = 0;
  bool test_abort_is_final = true;

  absl::Status Validate() const;
};

// Transfer progress: bytes done so far (including bytes committed by earlier attempts) and
// the total.
using TransferProgressFn = std::function<void(int64_t done_bytes, int64_t total_bytes)>;
// Called with each job state WatchJob streams.
using JobUpdateFn = std::function<void(const v1::Job& job)>;

// True for FAILED, SUCCEEDED and CANCELLED.
bool IsTerminal(v1::JobState state);

class AvatarClient {
 public:
  // Builds a channel to options.server (plaintext or TLS) with keepalive pings.
  static absl::StatusOr<std::unique_ptr<AvatarClient>> Connect(const ClientOptions& options);
  // Uses an existing channel (options.server and TLS fields are ignored).
  AvatarClient(std::shared_ptr<grpc::Channel> channel, ClientOptions options);

  // Uploads a file: SHA-256 of the file, StartUpload, then ResumeUpload. Returns the Video.
  absl::StatusOr<v1::Video> Upload(const std::string& path,
                                   const TransferProgressFn& progress = {});
  // Opens an upload session for `path` (name and size from the file).
  absl::StatusOr<v1::Upload> StartUpload(const std::string& path);
  // Continues session `upload_id` with the bytes of `path` from the server's committed
  // offset; reconnects after a drop (GetUpload, then continue) with bounded backoff. Also
  // resyncs that way on ABORTED / FAILED_PRECONDITION (another stream committed first, or
  // a stale offset).
  absl::StatusOr<v1::Video> ResumeUpload(const std::string& upload_id, const std::string& path,
                                         const TransferProgressFn& progress = {});
  absl::StatusOr<v1::Upload> GetUpload(const std::string& upload_id);

  // An empty idempotency_key is allowed; with one, the call is retried on UNAVAILABLE.
  absl::StatusOr<v1::Job> CreateAvatar(const std::vector<std::string>& video_ids,
                                       const v1::AvatarOptions& options,
                                       const std::string& idempotency_key = "");
  absl::StatusOr<v1::Job> TrackMotion(const std::string& video_id, const std::string& avatar_id,
                                      const v1::MotionOptions& options,
                                      const std::string& idempotency_key = "");
  absl::StatusOr<v1::Job> GetJob(const std::string& job_id);
  // One page (page_size 0 = server default of 50).
  absl::StatusOr<v1::ListJobsResponse> ListJobs(int page_size = 0,
                                                const std::string& page_token = "");
  // Follows next_page_token until the end or max_jobs jobs (0 = no limit).
  absl::StatusOr<std::vector<v1::Job>> ListAllJobs(int max_jobs = 0);
  absl::StatusOr<v1::Job> CancelJob(const std::string& job_id);
  // Follows the job with WatchJob until it finishes, reconnecting (and resuming the watch)
  // after UNAVAILABLE; returns the final Job whatever its state (check job.state()).
  absl::StatusOr<v1::Job> Wait(const std::string& job_id, const JobUpdateFn& on_update = {});
  // As Wait, but returns as soon as `done(job)` is true for a streamed state (or the job
  // finished), e.g. to wait for one stage's artifact.
  absl::StatusOr<v1::Job> WatchUntil(const std::string& job_id,
                                     const std::function<bool(const v1::Job&)>& done,
                                     const JobUpdateFn& on_update = {});

  // Downloads an artifact to out_path via a temp file beside it, resuming by offset after a
  // disconnect and checking the SHA-256 the server announces; renamed into place only when
  // complete and verified, so out_path never holds a partial file.
  absl::Status Download(const std::string& job_id, const std::string& artifact_name,
                        const std::string& out_path, const TransferProgressFn& progress = {});

  // Return the number of stored objects removed.
  absl::StatusOr<int64_t> DeleteVideo(const std::string& video_id);
  absl::StatusOr<int64_t> DeleteAvatar(const std::string& avatar_id);

  const ClientOptions& options() const { return options_; }

 private:
  struct FileInfo;
  absl::StatusOr<v1::Video> ResumeUploadImpl(const std::string& upload_id,
                                             const FileInfo& file,
                                             const TransferProgressFn& progress);
  // One UploadVideo stream from `offset`. Sets *sent to the bytes written in it.
  // One UploadVideo stream from `offset`; *call_bytes counts the bytes this call has sent
  // (all attempts), for the test hook.
  absl::StatusOr<v1::Video> UploadAttempt(const std::string& upload_id, const FileInfo& file,
                                          int64_t offset, const TransferProgressFn& progress,
                                          int64_t* call_bytes, bool* hook_armed);
  // Context with the bearer token and, if timeout_s > 0, a deadline.
  std::unique_ptr<grpc::ClientContext> NewContext(double timeout_s) const;
  // Sleeps before retry number `attempt` (0-based).
  void Backoff(int attempt) const;
  // Runs call(context, &response) with a deadline; if `retry`, repeats it after retryable
  // failures with backoff (for calls that are safe to repeat).
  template <typename Resp, typename CallFn>
  absl::StatusOr<Resp> Unary(bool retry, CallFn call) const;

  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::AvatarService::Stub> stub_;
};

}  // namespace avatar

#endif  // AVATAR_CLIENTS_CPP_AVATAR_CLIENT_H_

// AvatarClient uploads (StartUpload + client-streamed chunks, resumed from the server's
// committed offset after a drop) and downloads (server-streamed from an offset, verified by
// SHA-256, renamed into place only when complete).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "clients/cpp/avatar_client.h"
#include "clients/cpp/client_internal.h"
#include "common/rpc/grpc_status.h"
#include "common/util/ids.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"

namespace avatar {

namespace fs = std::filesystem;

struct AvatarClient::FileInfo {
  std::string path;
  std::string filename;  // Base name, for display on the server.
  int64_t size = 0;
  std::string sha256;    // Lowercase hex; empty until computed.
};

namespace {

// Server limit on StartUploadRequest.filename.
constexpr size_t kMaxFilenameBytes = 255;
// Read buffer for hashing.
constexpr size_t kHashBufferBytes = 1 << 20;

absl::StatusOr<int64_t> FileSize(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat("'", path, "' is not a readable regular file"));
  }
  const auto size = fs::file_size(path, ec);
  if (ec) return absl::NotFoundError(absl::StrCat("cannot stat '", path, "': ", ec.message()));
  return static_cast<int64_t>(size);
}

absl::StatusOr<std::string> HashFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open '", path, "'"));
  Sha256 hasher;
  std::string buffer(kHashBufferBytes, '\0');
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    hasher.Update(absl::string_view(buffer.data(), static_cast<size_t>(in.gcount())));
  }
  if (in.bad()) return absl::DataLossError(absl::StrCat("error reading '", path, "'"));
  return hasher.HexDigest();
}

// Removes a temp file unless released (the download succeeded and renamed it).
class TempFileGuard {
 public:
  explicit TempFileGuard(std::string path) : path_(std::move(path)) {}
  ~TempFileGuard() {
    if (!path_.empty()) std::remove(path_.c_str());
  }
  void Release() { path_.clear(); }

 private:
  std::string path_;
};

}  // namespace

absl::StatusOr<v1::Upload> AvatarClient::StartUpload(const std::string& path) {
  ASSIGN_OR_RETURN(int64_t size, FileSize(path));
  v1::StartUploadRequest request;
  std::string name = fs::path(path).filename().string();
  if (name.size() > kMaxFilenameBytes) name.resize(kMaxFilenameBytes);
  request.set_filename(name);
  request.set_size_bytes(size);
  // Not retried: a lost reply would leave an orphan session; the caller can call again.
  return Unary<v1::Upload>(false, [&](grpc::ClientContext* c, v1::Upload* r) {
    return stub_->StartUpload(c, request, r);
  });
}

absl::StatusOr<v1::Video> AvatarClient::Upload(const std::string& path,
                                               const TransferProgressFn& progress) {
  FileInfo file;
  file.path = path;
  // Hash first: a file that cannot be read should fail before a session exists.
  ASSIGN_OR_RETURN(file.size, FileSize(path));
  ASSIGN_OR_RETURN(file.sha256, HashFile(path));
  ASSIGN_OR_RETURN(v1::Upload session, StartUpload(path));
  return ResumeUploadImpl(session.upload_id(), file, progress);
}

absl::StatusOr<v1::Video> AvatarClient::ResumeUpload(const std::string& upload_id,
                                                     const std::string& path,
                                                     const TransferProgressFn& progress) {
  FileInfo file;
  file.path = path;
  ASSIGN_OR_RETURN(file.size, FileSize(path));
  ASSIGN_OR_RETURN(file.sha256, HashFile(path));
  return ResumeUploadImpl(upload_id, file, progress);
}

absl::StatusOr<v1::Video> AvatarClient::ResumeUploadImpl(const std::string& upload_id,
                                                         const FileInfo& file,
                                                         const TransferProgressFn& progress) {
  int failures = 0;
  int64_t best_committed = -1;
  int64_t call_bytes = 0;
  bool hook_armed = options_.test_abort_after_bytes > 0;
  for (;;) {
    auto session = GetUpload(upload_id);
    if (!session.ok()) return Annotate(session.status(), absl::StrCat("upload ", upload_id));
    if (session->size_bytes() != file.size) {
      return absl::InvalidArgumentError(absl::StrCat(
          "upload ", upload_id, " was opened for ", session->size_bytes(), " bytes but '",
          file.path, "' has ", file.size, ": resume it with the same file"));
    }
    const int64_t committed = session->committed_bytes();
    if (committed < 0 || committed > file.size) {
      return absl::InternalError(absl::StrCat("upload ", upload_id, ": server reports ",
                                              committed, " committed bytes of ", file.size));
    }
    // Progress since the last failure means the link works: start the retry budget again.
    if (committed > best_committed) {
      failures = 0;
      best_committed = committed;
    }
    if (progress) progress(committed, file.size);
    const bool hook_was_armed = hook_armed;
    auto video = UploadAttempt(upload_id, file, committed, progress, &call_bytes, &hook_armed);
    if (video.ok()) return video;
    const bool hook_ended_call = hook_was_armed && !hook_armed && options_.test_abort_is_final;
    // ABORTED: another stream of this session (e.g. one a dropped connection left behind)
    // committed first. FAILED_PRECONDITION: our offset was stale (the proto says: call
    // GetUpload and continue). Either way GetUpload has the offset to continue from.
    const bool retry = client_internal::IsRetryable(video.status()) ||
                       video.status().code() == absl::StatusCode::kAborted ||
                       video.status().code() == absl::StatusCode::kFailedPrecondition;
    if (hook_ended_call || !retry) {
      return Annotate(video.status(), absl::StrCat("upload ", upload_id));
    }
    if (failures >= options_.max_retries) {
      return Annotate(video.status(), absl::StrCat("upload ", upload_id, ": gave up after ",
                                                   failures, " retries"));
    }
    Backoff(failures++);
  }
}

absl::StatusOr<v1::Video> AvatarClient::UploadAttempt(const std::string& upload_id,
                                                      const FileInfo& file, int64_t offset,
                                                      const TransferProgressFn& progress,
                                                      int64_t* call_bytes, bool* hook_armed) {
  std::ifstream in(file.path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open '", file.path, "'"));
  in.seekg(offset);
  auto context = NewContext(0);
  v1::UploadVideoResponse response;
  auto writer = stub_->UploadVideo(context.get(), &response);
  std::string buffer;
  int64_t pos = offset;
  bool hook_fired = false;
  bool stream_broken = false;
  bool first = true;
  for (;;) {
    const int64_t n = std::min(options_.chunk_bytes, file.size - pos);
    buffer.resize(static_cast<size_t>(n));
    in.read(buffer.data(), n);
    if (in.gcount() != n) {
      context->TryCancel();
      writer->Finish();
      return absl::DataLossError(absl::StrCat("'", file.path, "' changed while uploading"));
    }
    v1::UploadVideoRequest request;
    if (first) request.set_upload_id(upload_id);
    first = false;
    request.set_offset(pos);
    request.set_data(std::move(buffer));
    buffer = std::string();
    const bool last = pos + n == file.size;
    if (last) {
      request.set_finish(true);
      request.set_sha256(file.sha256);
    }
    if (!writer->Write(request)) {
      stream_broken = true;  // The server ended the stream; Finish() says why.
      break;
    }
    pos += n;
    *call_bytes += n;
    if (progress) progress(pos, file.size);
    if (*hook_armed && *call_bytes >= options_.test_abort_after_bytes) {
      *hook_armed = false;
      hook_fired = true;
      context->TryCancel();
      break;
    }
    if (last) break;
  }
  if (!stream_broken && !hook_fired) writer->WritesDone();
  absl::Status status = FromGrpcStatus(writer->Finish());
  if (hook_fired) {
    if (options_.test_abort_is_final) {
      return absl::AbortedError(absl::StrCat("stream cancelled by test hook after ",
                                             *call_bytes, " bytes"));
    }
    return absl::UnavailableError("stream cancelled by test hook");
  }
  if (!status.ok()) return status;
  if (!response.has_video()) {
    // The stream closed cleanly without finishing (should not happen): resume from GetUpload.
    return absl::UnavailableError(absl::StrCat("UploadVideo ended at ",
                                               response.committed_bytes(),
                                               " bytes without a video"));
  }
  return response.video();
}

absl::Status AvatarClient::Download(const std::string& job_id, const std::string& artifact_name,
                                    const std::string& out_path,
                                    const TransferProgressFn& progress) {
  if (out_path.empty()) return absl::InvalidArgumentError("download: empty output path");
  // Temp file in the same directory so the final rename is atomic.
  const std::string temp_path = absl::StrCat(out_path, ".", NewId("part"));
  TempFileGuard guard(temp_path);
  std::ofstream out(temp_path, std::ios::binary | std::ios::trunc);
  if (!out) {
    return absl::FailedPreconditionError(
        absl::StrCat("cannot create '", temp_path, "': check the directory exists and is "
                     "writable"));
  }
  Sha256 hasher;
  int64_t received = 0;
  int64_t total = -1;
  std::string expected_sha;
  int64_t call_bytes = 0;
  bool hook_armed = options_.test_abort_after_bytes > 0;
  int failures = 0;
  for (;;) {
    v1::DownloadArtifactRequest request;
    request.set_job_id(job_id);
    request.set_artifact_name(artifact_name);
    request.set_offset(received);
    auto context = NewContext(0);
    auto reader = stub_->DownloadArtifact(context.get(), request);
    v1::DownloadArtifactResponse chunk;
    bool hook_fired = false;
    absl::Status local_error;
    while (reader->Read(&chunk)) {
      if (total < 0) {
        total = chunk.total_size();
        expected_sha = chunk.sha256();
      } else if (chunk.total_size() != total || chunk.sha256() != expected_sha) {
        local_error = absl::AbortedError(absl::StrCat(
            "artifact '", artifact_name, "' of ", job_id, " changed during the download"));
        break;
      }
      if (chunk.offset() != received) {
        local_error = absl::DataLossError(absl::StrCat(
            "server sent bytes at offset ", chunk.offset(), ", expected ", received));
        break;
      }
      absl::string_view data = chunk.data();
      if (hook_armed &&
          call_bytes + static_cast<int64_t>(data.size()) >= options_.test_abort_after_bytes) {
        // Keep only the bytes before the break, as if the connection died mid-message.
        data = data.substr(0, static_cast<size_t>(options_.test_abort_after_bytes - call_bytes));
        hook_armed = false;
        hook_fired = true;
      }
      out.write(data.data(), static_cast<std::streamsize>(data.size()));
      if (!out) {
        local_error = absl::DataLossError(absl::StrCat("error writing '", temp_path, "'"));
        break;
      }
      hasher.Update(data);
      received += static_cast<int64_t>(data.size());
      call_bytes += static_cast<int64_t>(data.size());
      if (!data.empty()) failures = 0;
      if (progress) progress(received, total);
      if (hook_fired) break;
    }
    if (!local_error.ok() || hook_fired) context->TryCancel();
    absl::Status status = FromGrpcStatus(reader->Finish());
    if (!local_error.ok()) return local_error;
    if (hook_fired) {
      if (options_.test_abort_is_final) {
        return absl::AbortedError(absl::StrCat("download cancelled by test hook after ",
                                               call_bytes, " bytes"));
      }
      status = absl::UnavailableError("download stream cancelled by test hook");
    }
    if (status.ok()) {
      if (total < 0) {
        return absl::DataLossError(
            absl::StrCat("server sent no data for artifact '", artifact_name, "'"));
      }
      if (received == total) break;
      if (received > total) {
        return absl::DataLossError(absl::StrCat("server sent ", received, " bytes for a ",
                                                total, "-byte artifact"));
      }
      status = absl::UnavailableError(
          absl::StrCat("download stream ended at ", received, " of ", total, " bytes"));
    }
    if (!client_internal::IsRetryable(status)) {
      return Annotate(status, absl::StrCat("download ", job_id, "/", artifact_name));
    }
    if (failures >= options_.max_retries) {
      return Annotate(status, absl::StrCat("download ", job_id, "/", artifact_name,
                                           ": gave up after ", failures, " retries"));
    }
    Backoff(failures++);
  }
  out.close();
  if (!out) return absl::DataLossError(absl::StrCat("error closing '", temp_path, "'"));
  const std::string actual_sha = hasher.HexDigest();
  if (actual_sha != expected_sha) {
    return absl::DataLossError(absl::StrCat("sha256 mismatch for '", artifact_name,
                                            "': received ", actual_sha, ", server announced ",
                                            expected_sha));
  }
  std::error_code ec;
  fs::rename(temp_path, out_path, ec);
  if (ec) {
    return absl::FailedPreconditionError(
        absl::StrCat("cannot rename '", temp_path, "' to '", out_path, "': ", ec.message()));
  }
  guard.Release();
  return absl::OkStatus();
}

}  // namespace avatar

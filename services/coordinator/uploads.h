// Resumable video uploads: a session (StartUpload) collects bytes in parts stored in the
// object store, so a dropped connection loses nothing already received and any coordinator
// sharing the stores can continue it. Finishing verifies the SHA-256, validates the video
// and publishes it under tenants/<t>/videos/<id>/source. No RPC code.
#ifndef AVATAR_SERVICES_COORDINATOR_UPLOADS_H_
#define AVATAR_SERVICES_COORDINATOR_UPLOADS_H_

#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "avatar/v1/avatar_service.pb.h"
#include "avatar/v1/coordinator_store.pb.h"
#include "common/jobstore/job_store.h"
#include "common/media/video_ingest.h"
#include "common/objstore/object_store.h"

namespace avatar {

struct UploadOptions {
  // Largest accepted file (RESOURCE_EXHAUSTED above it).
  int64_t max_upload_bytes = int64_t{2} << 30;
  // Largest chunk per message (INVALID_ARGUMENT above it).
  int64_t max_chunk_bytes = int64_t{4} << 20;
  // Local scratch for validating the finished file with OpenCV.
  std::string scratch_dir = "/tmp";
  // Validation of finished uploads (container, stream, duration, size, truncation).
  media::IngestOptions probe;

  absl::Status Validate() const;
};

class UploadManager {
 public:
  UploadManager(UploadOptions options, JobStore* jobs, ObjectStore* objects);

  absl::StatusOr<v1::Upload> StartUpload(const std::string& tenant,
                                         const v1::StartUploadRequest& request);
  absl::StatusOr<v1::Upload> GetUpload(const std::string& tenant, const std::string& upload_id);

  // Consumes one UploadVideo stream; `read_next` returns false at the end of the stream
  // (client done or connection dropped). Bytes received are committed either way; a
  // protocol error aborts the session and deletes what it stored.
  absl::StatusOr<v1::UploadVideoResponse> Receive(
      const std::string& tenant, const std::function<bool(v1::UploadVideoRequest*)>& read_next);

  // Video records.
  absl::StatusOr<v1::VideoRecordData> GetVideo(const std::string& tenant, const std::string& id);
  // Deletes the video's record and objects; returns objects deleted.
  absl::StatusOr<int64_t> DeleteVideo(const std::string& tenant, const std::string& id);

  static std::string VideoPrefix(const std::string& tenant, const std::string& video_id);

 private:
  absl::StatusOr<v1::Video> Finalize(const std::string& tenant, Record record,
                                     v1::UploadRecordData data, const std::string& sha256);
  // Deletes the session's parts and record; returns `status` for convenience.
  absl::Status Abort(const std::string& tenant, const std::string& upload_id, absl::Status status);

  UploadOptions options_;
  JobStore* jobs_;
  ObjectStore* objects_;
};

}  // namespace avatar

#endif  // AVATAR_SERVICES_COORDINATOR_UPLOADS_H_

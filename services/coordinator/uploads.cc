#include "services/coordinator/uploads.h"

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "common/util/ids.h"
#include "services/coordinator/records.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"
#include "google/protobuf/util/time_util.h"

namespace avatar {
namespace {

constexpr char kUploadKind[] = "upload";
constexpr char kVideoKind[] = "video";

std::string UploadPrefix(const std::string& tenant, const std::string& upload_id) {
  return absl::StrCat("tenants/", tenant, "/uploads/", upload_id, "/");
}

bool IsSha256Hex(const std::string& s) {
  if (s.size() != 64) return false;
  for (char c : s) {
    if (!absl::ascii_isxdigit(c) || absl::ascii_isupper(c)) return false;
  }
  return true;
}

}  // namespace

absl::Status UploadOptions::Validate() const {
  if (max_upload_bytes <= 0) return absl::InvalidArgumentError("max_upload_bytes must be > 0");
  if (max_chunk_bytes <= 0) return absl::InvalidArgumentError("max_chunk_bytes must be > 0");
  if (scratch_dir.empty()) return absl::InvalidArgumentError("scratch_dir is required");
  return probe.Validate();
}

UploadManager::UploadManager(UploadOptions options, JobStore* jobs, ObjectStore* objects)
    : options_(std::move(options)), jobs_(jobs), objects_(objects) {}

std::string UploadManager::VideoPrefix(const std::string& tenant, const std::string& video_id) {
  return absl::StrCat("tenants/", tenant, "/videos/", video_id, "/");
}

absl::StatusOr<v1::Upload> UploadManager::StartUpload(const std::string& tenant,
                                                      const v1::StartUploadRequest& request) {
  if (request.size_bytes() <= 0) {
    return absl::InvalidArgumentError("empty file: size_bytes must be > 0");
  }
  if (request.size_bytes() > options_.max_upload_bytes) {
    return absl::ResourceExhaustedError(
        absl::StrCat("file is ", request.size_bytes(), " bytes; the upload limit is ",
                     options_.max_upload_bytes, " bytes"));
  }
  if (request.filename().size() > 255) {
    return absl::InvalidArgumentError("filename longer than 255 bytes");
  }
  v1::UploadRecordData data;
  v1::Upload* up = data.mutable_upload();
  up->set_upload_id(NewId("upl"));
  up->set_filename(request.filename());
  up->set_size_bytes(request.size_bytes());
  up->set_committed_bytes(0);
  Record rec;
  rec.kind = kUploadKind;
  rec.id = up->upload_id();
  rec.tenant = tenant;
  rec.state = "OPEN";
  rec.data = data.SerializeAsString();
  RETURN_IF_ERROR(jobs_->Create(rec).status());
  return *up;
}

absl::StatusOr<v1::Upload> UploadManager::GetUpload(const std::string& tenant,
                                                    const std::string& upload_id) {
  ASSIGN_OR_RETURN(auto data, GetRecordData<v1::UploadRecordData>(*jobs_, kUploadKind, upload_id,
                                                                   tenant, "upload"));
  return data.upload();
}

absl::Status UploadManager::Abort(const std::string& tenant, const std::string& upload_id,
                                  absl::Status status) {
  objects_->DeletePrefix(UploadPrefix(tenant, upload_id)).IgnoreError();
  jobs_->Delete(kUploadKind, upload_id, tenant).IgnoreError();
  return status;
}

absl::StatusOr<v1::UploadVideoResponse> UploadManager::Receive(
    const std::string& tenant, const std::function<bool(v1::UploadVideoRequest*)>& read_next) {
  v1::UploadVideoRequest msg;
  if (!read_next(&msg)) return absl::InvalidArgumentError("empty upload stream");
  if (msg.upload_id().empty()) {
    return absl::InvalidArgumentError(
        "the first UploadVideo message needs upload_id (call StartUpload first)");
  }
  const std::string upload_id = msg.upload_id();
  Record rec;
  ASSIGN_OR_RETURN(v1::UploadRecordData data,
                   GetRecordData<v1::UploadRecordData>(*jobs_, kUploadKind, upload_id, tenant,
                                                       "upload", &rec));
  const int64_t committed = data.upload().committed_bytes();
  const int64_t declared = data.upload().size_bytes();
  if (msg.offset() != committed) {
    // A resuming client started from a stale offset (e.g. its previous stream was still
    // committing): nothing is wrong with the session, so keep it.
    return absl::FailedPreconditionError(absl::StrCat(
        "stream starts at byte ", msg.offset(), " but ", committed,
        " bytes are committed; call GetUpload and resume from committed_bytes"));
  }
  // Unique per stream: two streams of one session never share a part object; the record's
  // part_keys list (updated by compare-and-set) decides which parts count, in order.
  const std::string part_key = absl::StrCat(UploadPrefix(tenant, upload_id),
                                            absl::StrFormat("part-%016d-", committed), NewId("s"));
  ASSIGN_OR_RETURN(std::unique_ptr<ObjectWriter> writer, objects_->NewWriter(part_key));

  int64_t received = 0;
  bool finished = false;
  std::string sha256;
  while (true) {
    if (!msg.upload_id().empty() && msg.upload_id() != upload_id) {
      return Abort(tenant, upload_id,
                   absl::InvalidArgumentError("upload_id changed within one stream"));
    }
    if (msg.offset() != committed + received) {
      return Abort(tenant, upload_id,
                   absl::InvalidArgumentError(absl::StrCat(
                       "chunk offset gap: chunk starts at byte ", msg.offset(), " but ",
                       committed + received, " bytes were received; upload aborted")));
    }
    if (static_cast<int64_t>(msg.data().size()) > options_.max_chunk_bytes) {
      return Abort(tenant, upload_id,
                   absl::InvalidArgumentError(absl::StrCat("chunk of ", msg.data().size(),
                                                           " bytes exceeds the ",
                                                           options_.max_chunk_bytes,
                                                           "-byte chunk limit")));
    }
    if (committed + received + static_cast<int64_t>(msg.data().size()) > declared) {
      return Abort(tenant, upload_id,
                   absl::ResourceExhaustedError(absl::StrCat(
                       "upload exceeds its declared size of ", declared, " bytes; aborted")));
    }
    if (!msg.data().empty()) {
      absl::Status st = writer->Append(msg.data());
      if (!st.ok()) return Annotate(st, "storing upload chunk");
      received += msg.data().size();
    }
    if (msg.finish()) {
      finished = true;
      sha256 = msg.sha256();
      break;
    }
    if (!read_next(&msg)) break;  // client closed or dropped: keep what arrived
  }

  // Commit what this stream received as one part.
  if (received > 0) {
    RETURN_IF_ERROR(writer->Commit().status());
    data.add_part_keys(part_key);
    data.mutable_upload()->set_committed_bytes(committed + received);
    rec.data = data.SerializeAsString();
    auto updated = jobs_->Update(rec);
    if (!updated.ok()) {
      // Another stream of the same session won the race: drop our part.
      objects_->Delete(part_key).IgnoreError();
      return Annotate(updated.status(), "concurrent stream on the same upload");
    }
    rec = *std::move(updated);
  }
  v1::UploadVideoResponse response;
  response.set_committed_bytes(data.upload().committed_bytes());
  if (!finished) return response;
  ASSIGN_OR_RETURN(*response.mutable_video(), Finalize(tenant, rec, data, sha256));
  return response;
}

absl::StatusOr<v1::Video> UploadManager::Finalize(const std::string& tenant, Record record,
                                                  v1::UploadRecordData data,
                                                  const std::string& sha256) {
  const v1::Upload& up = data.upload();
  if (up.committed_bytes() != up.size_bytes()) {
    return Abort(tenant, up.upload_id(),
                 absl::InvalidArgumentError(absl::StrCat(
                     "upload finished at ", up.committed_bytes(), " of ", up.size_bytes(),
                     " declared bytes; aborted")));
  }
  if (!IsSha256Hex(sha256)) {
    return Abort(tenant, up.upload_id(),
                 absl::InvalidArgumentError(
                     "finish needs sha256 as 64 lowercase hex digits; upload aborted"));
  }
  const std::string video_id = NewId("vid");
  const std::string key = VideoPrefix(tenant, video_id) + "source";
  // Compose the parts into the video object and a local copy for validation, hashing as
  // we go.
  std::filesystem::create_directories(options_.scratch_dir);
  const std::string local =
      (std::filesystem::path(options_.scratch_dir) / (video_id + ".upload")).string();
  struct Cleanup {
    std::string path;
    ~Cleanup() { std::remove(path.c_str()); }
  } cleanup{local};
  auto writer = objects_->NewWriter(key);
  if (!writer.ok()) return writer.status();
  {
    std::ofstream out(local, std::ios::binary | std::ios::trunc);
    if (!out) return absl::InternalError(absl::StrCat("cannot write scratch file ", local));
    // One part (an upload that never broke) is the whole file: the store hashed it when the
    // part was committed, so its digest needs no second pass.
    const bool single_part = data.part_keys_size() == 1;
    Sha256 hash;
    std::string buf;
    std::string actual;
    for (const std::string& part : data.part_keys()) {
      ASSIGN_OR_RETURN(auto reader, objects_->NewReader(part));
      if (single_part) actual = reader->info().sha256;
      while (true) {
        RETURN_IF_ERROR(reader->Read(4 << 20, &buf));
        if (buf.empty()) break;
        if (!single_part) hash.Update(buf);
        RETURN_IF_ERROR((*writer)->Append(buf));
        out.write(buf.data(), buf.size());
      }
    }
    out.close();
    if (!out) return absl::InternalError(absl::StrCat("cannot write scratch file ", local));
    if (!single_part) actual = hash.HexDigest();
    if (actual != sha256) {
      return Abort(tenant, up.upload_id(),
                   absl::InvalidArgumentError(absl::StrCat(
                       "sha256 mismatch: client sent ", sha256, " but the server received ",
                       actual, "; upload aborted")));
    }
  }
  auto probe = media::ProbeVideo(local, options_.probe);
  if (!probe.ok()) {
    return Abort(tenant, up.upload_id(), Annotate(probe.status(), "video rejected"));
  }
  ASSIGN_OR_RETURN(ObjectInfo info, (*writer)->Commit());

  v1::VideoRecordData vdata;
  v1::Video* video = vdata.mutable_video();
  video->set_video_id(video_id);
  video->set_filename(up.filename());
  video->set_size_bytes(info.size);
  video->set_sha256(info.sha256);
  video->set_width(probe->facts.width);
  video->set_height(probe->facts.height);
  video->set_fps(probe->facts.fps);
  video->set_duration_s(probe->facts.duration_s);
  video->set_rotation_deg(probe->facts.rotation_cw_deg);
  *video->mutable_create_time() = google::protobuf::util::TimeUtil::GetCurrentTime();
  vdata.set_key(key);
  Record vrec;
  vrec.kind = kVideoKind;
  vrec.id = video_id;
  vrec.tenant = tenant;
  vrec.state = "READY";
  vrec.data = vdata.SerializeAsString();
  auto created = jobs_->Create(vrec);
  if (!created.ok()) {
    objects_->Delete(key).IgnoreError();
    return created.status();
  }
  Abort(tenant, up.upload_id(), absl::OkStatus()).IgnoreError();  // session done: drop parts
  return *video;
}

absl::StatusOr<v1::VideoRecordData> UploadManager::GetVideo(const std::string& tenant,
                                                            const std::string& id) {
  return GetRecordData<v1::VideoRecordData>(*jobs_, kVideoKind, id, tenant, "video");
}

absl::StatusOr<int64_t> UploadManager::DeleteVideo(const std::string& tenant,
                                                   const std::string& id) {
  RETURN_IF_ERROR(GetVideo(tenant, id).status());
  ASSIGN_OR_RETURN(int64_t n, objects_->DeletePrefix(VideoPrefix(tenant, id)));
  RETURN_IF_ERROR(jobs_->Delete(kVideoKind, id, tenant));
  return n;
}

}  // namespace avatar

#include "services/coordinator/coordinator.h"

#include <thread>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/rpc/grpc_status.h"
#include "common/util/ids.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"
#include "services/coordinator/records.h"
#include "google/protobuf/util/time_util.h"

namespace avatar {
namespace {

using google::protobuf::util::TimeUtil;

constexpr char kJobKind[] = "job";
constexpr char kAvatarKind[] = "avatar";

bool IsTerminal(v1::JobState s) {
  return s == v1::SUCCEEDED || s == v1::FAILED || s == v1::CANCELLED;
}

std::string JobPrefix(const std::string& tenant, const std::string& job_id) {
  return absl::StrCat("tenants/", tenant, "/jobs/", job_id, "/");
}

std::string AvatarPrefix(const std::string& tenant, const std::string& avatar_id) {
  return absl::StrCat("tenants/", tenant, "/avatars/", avatar_id, "/");
}

// Whole-job progress from stage weights.
void UpdateJobProgress(v1::Job* job) {
  const auto& specs = StagesFor(job->kind());
  double total = 0, done = 0;
  for (int i = 0; i < job->stages_size() && i < static_cast<int>(specs.size()); ++i) {
    total += specs[i].weight;
    const auto& st = job->stages(i);
    if (st.state() == v1::STAGE_SUCCEEDED) {
      done += specs[i].weight;
    } else if (st.state() == v1::STAGE_RUNNING) {
      done += specs[i].weight * st.fraction_done();
    }
  }
  double f = total > 0 ? done / total : 0;
  job->set_fraction_done(f);
  // ETA from the elapsed time of this run at the current rate; unknown early on.
  double elapsed = 0;
  if (job->has_create_time()) {
    elapsed = absl::ToDoubleSeconds(absl::Now() - absl::FromUnixMicros(TimeUtil::TimestampToMicroseconds(job->create_time())));
  }
  job->set_eta_seconds(f > 0.02 && f < 1 ? elapsed * (1 - f) / f : (f >= 1 ? 0 : -1));
}

void FinishJob(v1::Job* job, v1::JobState state, const absl::Status& error) {
  job->set_state(state);
  *job->mutable_end_time() = TimeUtil::GetCurrentTime();
  job->set_eta_seconds(0);
  if (!error.ok()) {
    job->set_error_code(StatusCodeName(error.code()));
    job->set_error_message(std::string(error.message()));
    job->set_message(absl::StrCat(StatusCodeName(error.code()), ": ", error.message()));
  }
  for (auto& st : *job->mutable_stages()) {
    if (st.state() == v1::STAGE_PENDING) st.set_state(v1::STAGE_SKIPPED);
    if (st.state() == v1::STAGE_RUNNING) {
      st.set_state(state == v1::CANCELLED ? v1::STAGE_CANCELLED : v1::STAGE_FAILED);
      *st.mutable_end_time() = TimeUtil::GetCurrentTime();
    }
  }
}

}  // namespace

struct Coordinator::JobState {
  Record record;
  v1::JobRecordData data;
};

absl::Status CoordinatorOptions::Validate() const {
  if (progress_persist_interval_s < 0) {
    return absl::InvalidArgumentError("progress_persist_interval_s must be >= 0");
  }
  if (max_videos_per_job < 1) return absl::InvalidArgumentError("max_videos_per_job must be >= 1");
  return absl::OkStatus();
}

Coordinator::Coordinator(CoordinatorOptions options, JobStore* jobs, ObjectStore* objects,
                         UploadManager* uploads, WorkerPool* workers)
    : options_(std::move(options)),
      jobs_(jobs),
      objects_(objects),
      uploads_(uploads),
      workers_(workers) {}

Coordinator::~Coordinator() { Shutdown(); }

bool Coordinator::shutting_down() const {
  absl::MutexLock lock(&mu_);
  return shutting_down_;
}

absl::Status Coordinator::Start() {
  ASSIGN_OR_RETURN(std::vector<Record> open,
                   jobs_->ListByState(kJobKind, {"PENDING", "RUNNING"}));
  for (const Record& r : open) Launch(r.tenant, r.id);
  return absl::OkStatus();
}

void Coordinator::Shutdown() {
  absl::MutexLock lock(&mu_);
  shutting_down_ = true;
  for (auto& [id, token] : runners_) token->Cancel();
  ++change_counter_;  // wake watchers
  mu_.Await(absl::Condition(
      +[](std::map<std::string, std::shared_ptr<CancelToken>>* m) { return m->empty(); },
      &runners_));
}

void Coordinator::Notify() {
  absl::MutexLock lock(&mu_);
  ++change_counter_;
}

absl::StatusOr<Coordinator::JobState> Coordinator::Load(const std::string& tenant,
                                                        const std::string& job_id) {
  JobState st;
  ASSIGN_OR_RETURN(st.data, GetRecordData<v1::JobRecordData>(*jobs_, kJobKind, job_id, tenant,
                                                             "job", &st.record));
  return st;
}

void Coordinator::CachePut(const std::string& tenant, const std::string& job_id,
                           int64_t version, const v1::Job& job) {
  if (!options_.cache_jobs) return;
  auto copy = std::make_shared<const v1::Job>(job);
  absl::MutexLock lock(&cache_mu_);
  CachedJob& slot = cache_[job_id];
  if (slot.job != nullptr && slot.version >= version) return;  // a newer copy is in already
  slot.tenant = tenant;
  slot.version = version;
  slot.job = std::move(copy);
  if (static_cast<int>(cache_.size()) > options_.max_cached_jobs) {
    // Drop finished jobs (they are re-read on demand); running ones stay hot.
    for (auto it = cache_.begin(); it != cache_.end();) {
      if (it->first != job_id && IsTerminal(it->second.job->state())) {
        cache_.erase(it++);
      } else {
        ++it;
      }
    }
  }
}

absl::StatusOr<Coordinator::CachedJob> Coordinator::GetCached(const std::string& tenant,
                                                              const std::string& job_id) {
  if (options_.cache_jobs) {
    absl::ReaderMutexLock lock(&cache_mu_);
    auto it = cache_.find(job_id);
    // Another tenant's id answers NOT_FOUND through the store path below, as before.
    if (it != cache_.end() && it->second.tenant == tenant) return it->second;
  }
  ASSIGN_OR_RETURN(JobState st, Load(tenant, job_id));
  CachePut(tenant, job_id, st.record.version, st.data.job());
  CachedJob c;
  c.tenant = tenant;
  c.version = st.record.version;
  c.job = std::make_shared<const v1::Job>(st.data.job());
  return c;
}

absl::StatusOr<v1::Job> Coordinator::Mutate(const std::string& tenant, const std::string& job_id,
                                            const std::function<void(v1::JobRecordData*)>& fn) {
  for (int attempt = 0; attempt < 100; ++attempt) {
    ASSIGN_OR_RETURN(JobState st, Load(tenant, job_id));
    fn(&st.data);
    *st.data.mutable_job()->mutable_update_time() = TimeUtil::GetCurrentTime();
    st.record.state = v1::JobState_Name(st.data.job().state());
    st.record.data = st.data.SerializeAsString();
    auto updated = jobs_->Update(st.record);
    if (updated.ok()) {
      CachePut(tenant, job_id, updated->version, st.data.job());
      Notify();
      return st.data.job();
    }
    if (updated.status().code() != absl::StatusCode::kAborted) return updated.status();
  }
  return absl::AbortedError(absl::StrCat("job '", job_id, "': too many concurrent updates"));
}

absl::StatusOr<v1::Job> Coordinator::CreateJob(const std::string& tenant, v1::JobRecordData data,
                                               const std::string& fingerprint) {
  if (shutting_down()) return absl::UnavailableError("server is shutting down");
  v1::Job* job = data.mutable_job();
  const std::string key = job->idempotency_key();
  if (key.size() > 128) return absl::InvalidArgumentError("idempotency_key longer than 128 bytes");
  if (!key.empty()) {
    auto existing = jobs_->GetByAltKey(kJobKind, tenant, key);
    if (existing.ok()) {
      v1::JobRecordData old;
      old.ParseFromString(existing->data);
      if (old.request_fingerprint() != fingerprint) {
        return absl::AlreadyExistsError(absl::StrCat(
            "idempotency_key '", key, "' was used for a different request (job ",
            existing->id, ")"));
      }
      return old.job();
    }
    if (existing.status().code() != absl::StatusCode::kNotFound) return existing.status();
  }
  job->set_job_id(NewId("job"));
  job->set_state(v1::PENDING);
  job->set_message("waiting for a worker");
  job->set_eta_seconds(-1);
  *job->mutable_create_time() = TimeUtil::GetCurrentTime();
  *job->mutable_update_time() = job->create_time();
  for (const StageSpec& spec : StagesFor(job->kind())) {
    v1::Stage* st = job->add_stages();
    st->set_name(spec.name);
    for (const auto& d : spec.depends_on) st->add_depends_on(d);
    st->set_state(v1::STAGE_PENDING);
  }
  data.set_request_fingerprint(fingerprint);
  Record rec;
  rec.kind = kJobKind;
  rec.id = job->job_id();
  rec.tenant = tenant;
  rec.alt_key = key;
  rec.state = "PENDING";
  rec.data = data.SerializeAsString();
  auto created = jobs_->Create(rec);
  if (created.ok()) CachePut(tenant, job->job_id(), created->version, *job);
  if (!created.ok()) {
    // Lost a race on the idempotency key: return the winner's job.
    if (created.status().code() == absl::StatusCode::kAlreadyExists && !key.empty()) {
      auto existing = jobs_->GetByAltKey(kJobKind, tenant, key);
      if (existing.ok()) {
        v1::JobRecordData old;
        old.ParseFromString(existing->data);
        if (old.request_fingerprint() == fingerprint) return old.job();
      }
    }
    return created.status();
  }
  Launch(tenant, job->job_id());
  return *job;
}

absl::StatusOr<v1::Job> Coordinator::CreateAvatar(const std::string& tenant,
                                                  const v1::CreateAvatarRequest& request) {
  if (request.video_ids().empty()) {
    return absl::InvalidArgumentError("CreateAvatar needs at least one video_id");
  }
  if (request.video_ids_size() > options_.max_videos_per_job) {
    return absl::InvalidArgumentError(absl::StrCat("at most ", options_.max_videos_per_job,
                                                   " videos per job"));
  }
  const v1::AvatarOptions& o = request.options();
  const int res = o.train_resolution();
  if (res != 0 && res != 64 && res != 128 && res != 256 && res != 384) {
    return absl::InvalidArgumentError(
        absl::StrCat("train_resolution ", res, " is not one of 64, 128, 256, 384"));
  }
  const int tex = o.texture_size();
  if (tex != 0 && (tex < 256 || tex > 4096 || (tex & (tex - 1)) != 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("texture_size ", tex, " must be a power of two in [256, 4096]"));
  }
  if (o.turntable_count() != 0 && (o.turntable_count() < 10 || o.turntable_count() > 2000)) {
    return absl::InvalidArgumentError("turntable_count must be in [10, 2000]");
  }
  if (o.extract_fps() < 0 || o.extract_fps() > 60) {
    return absl::InvalidArgumentError("extract_fps must be in [0, 60]");
  }
  if (o.train_steps() < 0) return absl::InvalidArgumentError("train_steps must be >= 0");
  if (o.min_usable_frames() < 0) return absl::InvalidArgumentError("min_usable_frames must be >= 0");
  if (o.min_yaw_coverage_deg() > 90) {
    return absl::InvalidArgumentError("min_yaw_coverage_deg must be <= 90");
  }
  if (o.holdout_fraction() >= 0.5) {
    return absl::InvalidArgumentError("holdout_fraction must be < 0.5 (most frames train)");
  }
  if (o.texture_views() < 0 || o.texture_views() > 200) {
    return absl::InvalidArgumentError("texture_views must be in [0, 200]");
  }
  v1::JobRecordData data;
  v1::Job* job = data.mutable_job();
  job->set_kind(v1::CREATE_AVATAR);
  for (const std::string& vid : request.video_ids()) {
    ASSIGN_OR_RETURN(v1::VideoRecordData v, uploads_->GetVideo(tenant, vid));
    job->add_video_ids(vid);
    (*data.mutable_outputs())[absl::StrCat("video.", vid)] = v.key();
  }
  *job->mutable_avatar_options() = o;
  job->set_idempotency_key(request.idempotency_key());
  v1::CreateAvatarRequest fp = request;
  fp.clear_idempotency_key();
  return CreateJob(tenant, std::move(data), Sha256Hex(fp.SerializeAsString()));
}

absl::StatusOr<v1::Job> Coordinator::TrackMotion(const std::string& tenant,
                                                 const v1::TrackMotionRequest& request) {
  if (request.video_id().empty()) return absl::InvalidArgumentError("TrackMotion needs video_id");
  const std::string& solver = request.options().solver();
  if (!solver.empty() && solver != "regressor" && solver != "inverse-rendering" &&
      solver != "landmarks") {
    return absl::InvalidArgumentError(absl::StrCat(
        "solver '", solver, "' is not one of regressor, inverse-rendering, landmarks"));
  }
  if (request.options().extract_fps() < 0 || request.options().extract_fps() > 240) {
    return absl::InvalidArgumentError("extract_fps must be in [0, 240]");
  }
  if (request.options().synthetic_samples() < 0) {
    return absl::InvalidArgumentError("synthetic_samples must be >= 0");
  }
  if (request.options().train_steps() < 0) return absl::InvalidArgumentError("train_steps must be >= 0");
  if (request.options().regressor_steps() < 0) {
    return absl::InvalidArgumentError("regressor_steps must be >= 0");
  }
  const double smooth = request.options().temporal_smoothing_frames();
  if (!(smooth >= 0 && smooth <= 100)) {
    return absl::InvalidArgumentError("temporal_smoothing_frames must be in [0, 100]");
  }
  const int32_t calib = request.options().marker_calibration_renders();
  if (calib < -1 || calib > 2000) {
    return absl::InvalidArgumentError(absl::StrCat(
        "marker_calibration_renders must be -1 (off), 0 (default) or 1..2000, got ", calib));
  }
  const int32_t label_renders = request.options().label_model_renders();
  if (!(label_renders == -1 || label_renders == 0 || (label_renders >= 100 && label_renders <= 20000))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "label_model_renders must be -1 (off), 0 (default) or 100..20000, got ", label_renders));
  }
  const double blend = request.options().label_model_blend();
  if (!(blend == -1 || (blend >= 0 && blend <= 1))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "label_model_blend must be -1 (none), 0 (default) or in (0, 1], got ", blend));
  }
  const double irw = request.options().inverse_rendering_landmark_weight();
  if (!(irw == -1 || (irw >= 0 && irw <= 10000))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "inverse_rendering_landmark_weight must be -1 (off), 0 (default) or in (0, 10000], got ",
        irw));
  }
  const std::string& precision = request.options().regressor_precision();
  if (!precision.empty() && precision != "float" && precision != "int8") {
    return absl::InvalidArgumentError(absl::StrCat(
        "regressor_precision must be \"\" (default), \"float\" or \"int8\", got \"",
        absl::CEscape(precision.substr(0, 32)), "\""));
  }
  v1::JobRecordData data;
  v1::Job* job = data.mutable_job();
  job->set_kind(v1::TRACK_MOTION);
  ASSIGN_OR_RETURN(v1::VideoRecordData v, uploads_->GetVideo(tenant, request.video_id()));
  job->add_video_ids(request.video_id());
  (*data.mutable_outputs())[absl::StrCat("video.", request.video_id())] = v.key();
  if (!request.avatar_id().empty()) {
    ASSIGN_OR_RETURN(auto a, GetRecordData<v1::AvatarRecordData>(*jobs_, kAvatarKind,
                                                                 request.avatar_id(), tenant,
                                                                 "avatar"));
    (*data.mutable_outputs())["avatar"] = a.glb_key();
    job->set_avatar_id(request.avatar_id());
  }
  *job->mutable_motion_options() = request.options();
  job->set_idempotency_key(request.idempotency_key());
  v1::TrackMotionRequest fp = request;
  fp.clear_idempotency_key();
  return CreateJob(tenant, std::move(data), Sha256Hex(fp.SerializeAsString()));
}

absl::StatusOr<v1::Job> Coordinator::GetJob(const std::string& tenant, const std::string& job_id) {
  ASSIGN_OR_RETURN(CachedJob c, GetCached(tenant, job_id));
  return *c.job;
}

absl::StatusOr<v1::Job> Coordinator::CancelJob(const std::string& tenant,
                                               const std::string& job_id) {
  ASSIGN_OR_RETURN(JobState st, Load(tenant, job_id));
  if (IsTerminal(st.data.job().state())) return st.data.job();
  ASSIGN_OR_RETURN(v1::Job job, Mutate(tenant, job_id, [](v1::JobRecordData* d) {
    if (IsTerminal(d->job().state())) return;
    d->set_cancel_requested(true);
    d->mutable_job()->set_message("cancelling");
  }));
  std::shared_ptr<CancelToken> token;
  {
    absl::MutexLock lock(&mu_);
    auto it = runners_.find(job_id);
    if (it != runners_.end()) token = it->second;
  }
  if (token) {
    token->Cancel();
  } else {
    // No runner (e.g. it already stopped): finish the cancellation here.
    return Mutate(tenant, job_id, [](v1::JobRecordData* d) {
      if (!IsTerminal(d->job().state())) {
        FinishJob(d->mutable_job(), v1::CANCELLED, absl::OkStatus());
        d->mutable_job()->set_message("cancelled");
      }
    });
  }
  return job;
}

absl::StatusOr<v1::ListJobsResponse> Coordinator::ListJobs(const std::string& tenant,
                                                           const v1::ListJobsRequest& request) {
  int page_size = request.page_size() == 0 ? 50 : request.page_size();
  if (page_size < 1 || page_size > 1000) {
    return absl::InvalidArgumentError("page_size must be in [1, 1000]");
  }
  ASSIGN_OR_RETURN(RecordPage page, jobs_->List(kJobKind, tenant, page_size, request.page_token()));
  v1::ListJobsResponse resp;
  for (const Record& r : page.records) {
    v1::JobRecordData d;
    if (d.ParseFromString(r.data)) *resp.add_jobs() = d.job();
  }
  resp.set_next_page_token(page.next_page_token);
  return resp;
}

absl::StatusOr<v1::Job> Coordinator::WaitForChange(const std::string& tenant,
                                                   const std::string& job_id, int64_t* version,
                                                   absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (true) {
    int64_t counter;
    {
      absl::MutexLock lock(&mu_);
      counter = change_counter_;
    }
    ASSIGN_OR_RETURN(CachedJob c, GetCached(tenant, job_id));
    if (c.version > *version || IsTerminal(c.job->state()) || absl::Now() >= deadline ||
        shutting_down()) {
      *version = c.version;
      return *c.job;
    }
    absl::MutexLock lock(&mu_);
    auto changed = [this, counter]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
      return change_counter_ != counter;
    };
    mu_.AwaitWithDeadline(absl::Condition(&changed), deadline);
  }
}

absl::StatusOr<ArtifactHandle> Coordinator::GetArtifact(const std::string& tenant,
                                                        const std::string& job_id,
                                                        const std::string& artifact_name) {
  ASSIGN_OR_RETURN(JobState st, Load(tenant, job_id));
  auto it = st.data.artifact_keys().find(artifact_name);
  if (it == st.data.artifact_keys().end()) {
    std::string names;
    for (const auto& a : st.data.job().artifacts()) absl::StrAppend(&names, names.empty() ? "" : ", ", a.name());
    return absl::NotFoundError(absl::StrCat("job '", job_id, "' has no artifact '", artifact_name,
                                            "'", names.empty() ? "" : absl::StrCat(" (has: ", names, ")")));
  }
  ArtifactHandle h;
  h.key = it->second;
  ASSIGN_OR_RETURN(h.info, objects_->Stat(h.key));
  return h;
}

absl::StatusOr<int64_t> Coordinator::DeleteAvatar(const std::string& tenant,
                                                  const std::string& avatar_id) {
  RETURN_IF_ERROR(GetRecord(*jobs_, kAvatarKind, avatar_id, tenant, "avatar").status());
  ASSIGN_OR_RETURN(int64_t n, objects_->DeletePrefix(AvatarPrefix(tenant, avatar_id)));
  RETURN_IF_ERROR(jobs_->Delete(kAvatarKind, avatar_id, tenant));
  return n;
}

void Coordinator::Launch(const std::string& tenant, const std::string& job_id) {
  auto token = std::make_shared<CancelToken>();
  {
    absl::MutexLock lock(&mu_);
    if (shutting_down_ || runners_.count(job_id)) return;
    runners_[job_id] = token;
  }
  std::thread([this, tenant, job_id] { RunJob(tenant, job_id); }).detach();
}

void Coordinator::RunJob(const std::string& tenant, const std::string& job_id) {
  std::shared_ptr<CancelToken> token;
  {
    absl::MutexLock lock(&mu_);
    token = runners_[job_id];
  }
  // A resumed job may have been cancelled while no runner existed.
  while (Step(tenant, job_id, token.get())) {
  }
  absl::MutexLock lock(&mu_);
  runners_.erase(job_id);
  ++change_counter_;
}

bool Coordinator::Step(const std::string& tenant, const std::string& job_id, CancelToken* cancel) {
  auto loaded = Load(tenant, job_id);
  if (!loaded.ok()) return false;
  const v1::JobRecordData& data = loaded->data;
  const v1::Job& job = data.job();
  if (IsTerminal(job.state())) return false;
  if (shutting_down()) return false;
  if (data.cancel_requested()) {
    Mutate(tenant, job_id, [](v1::JobRecordData* d) {
      FinishJob(d->mutable_job(), v1::CANCELLED, absl::OkStatus());
      d->mutable_job()->set_message("cancelled");
    }).IgnoreError();
    return false;
  }
  // Next stage: the first not yet succeeded whose dependencies all succeeded.
  int next = -1;
  for (int i = 0; i < job.stages_size() && next < 0; ++i) {
    const v1::Stage& st = job.stages(i);
    if (st.state() == v1::STAGE_SUCCEEDED) continue;
    bool ready = true;
    for (const auto& dep : st.depends_on()) {
      for (const auto& other : job.stages()) {
        if (other.name() == dep && other.state() != v1::STAGE_SUCCEEDED) ready = false;
      }
    }
    if (ready) next = i;
  }
  if (next < 0) {
    // Everything succeeded: publish the avatar (if the job made one) and finish.
    std::string avatar_id;
    auto glb = data.artifact_keys().find("avatar.glb");
    if (job.kind() == v1::CREATE_AVATAR && glb != data.artifact_keys().end()) {
      avatar_id = job.avatar_id().empty() ? NewId("avt") : job.avatar_id();
      v1::AvatarRecordData a;
      a.set_avatar_id(avatar_id);
      a.set_job_id(job_id);
      a.set_glb_key(glb->second);
      *a.mutable_create_time() = TimeUtil::GetCurrentTime();
      Record rec;
      rec.kind = kAvatarKind;
      rec.id = avatar_id;
      rec.tenant = tenant;
      rec.state = "READY";
      rec.data = a.SerializeAsString();
      auto created = jobs_->Create(rec);
      if (!created.ok() && created.status().code() != absl::StatusCode::kAlreadyExists) {
        return true;  // retry the step
      }
    }
    Mutate(tenant, job_id, [&](v1::JobRecordData* d) {
      if (!avatar_id.empty()) d->mutable_job()->set_avatar_id(avatar_id);
      FinishJob(d->mutable_job(), v1::SUCCEEDED, absl::OkStatus());
      d->mutable_job()->set_fraction_done(1);
      d->mutable_job()->set_message("done");
    }).IgnoreError();
    return false;
  }

  const v1::Stage& stage = job.stages(next);
  const StageSpec* spec = FindStage(job.kind(), stage.name());
  auto fail = [&](const absl::Status& error) {
    Mutate(tenant, job_id, [&](v1::JobRecordData* d) {
      v1::Stage* st = d->mutable_job()->mutable_stages(next);
      st->set_state(v1::STAGE_FAILED);
      st->set_message(std::string(error.message()));
      *st->mutable_end_time() = TimeUtil::GetCurrentTime();
      FinishJob(d->mutable_job(), v1::FAILED, error);
    }).IgnoreError();
    return false;
  };
  if (spec == nullptr) return fail(absl::InternalError("unknown stage " + stage.name()));

  // Is the stage in this build? Ask the worker type (cached after the first answer).
  auto available = workers_->ListStages(spec->worker);
  if (!available.ok()) {
    if (available.status().code() == absl::StatusCode::kUnavailable) {
      // Worker not reachable: dispatch (below) retries with backoff and fails clearly.
    } else {
      return fail(available.status());
    }
  } else if (std::find(available->begin(), available->end(), stage.name()) == available->end()) {
    return fail(absl::FailedPreconditionError(
        absl::StrCat("stage '", stage.name(), "' not available in this build")));
  }

  v1::StageRequest request;
  request.set_job_id(job_id);
  request.set_tenant(tenant);
  request.set_kind(job.kind());
  request.set_stage(stage.name());
  for (const auto& [k, v] : data.outputs()) (*request.mutable_inputs())[k] = v;
  request.set_output_prefix(absl::StrCat(JobPrefix(tenant, job_id), stage.name(), "/"));
  *request.mutable_avatar_options() = job.avatar_options();
  *request.mutable_motion_options() = job.motion_options();
  request.set_attempt(stage.attempts() + 1);

  Mutate(tenant, job_id, [&](v1::JobRecordData* d) {
    v1::Job* j = d->mutable_job();
    j->set_state(v1::RUNNING);
    j->set_current_stage(stage.name());
    j->set_message(absl::StrCat("running ", stage.name()));
    v1::Stage* st = j->mutable_stages(next);
    st->set_state(v1::STAGE_RUNNING);
    st->set_fraction_done(0);
    if (!st->has_start_time()) *st->mutable_start_time() = TimeUtil::GetCurrentTime();
    UpdateJobProgress(j);
  }).IgnoreError();

  absl::Time last_persist = absl::InfinitePast();
  auto on_update = [&](const v1::StageUpdate& u) {
    absl::Time now = absl::Now();
    if (now - last_persist < absl::Seconds(options_.progress_persist_interval_s)) return;
    last_persist = now;
    Mutate(tenant, job_id, [&](v1::JobRecordData* d) {
      v1::Stage* st = d->mutable_job()->mutable_stages(next);
      st->set_fraction_done(std::clamp(u.fraction_done(), 0.0, 1.0));
      st->set_message(u.message());
      d->mutable_job()->set_message(absl::StrCat(stage.name(), ": ", u.message()));
      UpdateJobProgress(d->mutable_job());
    }).IgnoreError();
  };
  auto on_attempt = [&](int attempt) {
    Mutate(tenant, job_id, [&](v1::JobRecordData* d) {
      d->mutable_job()->mutable_stages(next)->set_attempts(attempt);
    }).IgnoreError();
  };
  absl::StatusOr<v1::StageUpdate> result =
      workers_->Run(spec->worker, request, cancel, on_update, on_attempt);

  if (!result.ok() && result.status().code() == absl::StatusCode::kCancelled) {
    if (shutting_down()) {
      // Leave the stage to be re-run when the coordinator comes back.
      Mutate(tenant, job_id, [&](v1::JobRecordData* d) {
        v1::Stage* st = d->mutable_job()->mutable_stages(next);
        st->set_state(v1::STAGE_PENDING);
        st->set_message("interrupted by shutdown; resumes on restart");
      }).IgnoreError();
      return false;
    }
    Mutate(tenant, job_id, [](v1::JobRecordData* d) {
      FinishJob(d->mutable_job(), v1::CANCELLED, absl::OkStatus());
      d->mutable_job()->set_message("cancelled");
    }).IgnoreError();
    return false;
  }
  if (!result.ok()) return fail(result.status());

  // Record outputs and artifacts.
  std::vector<v1::Artifact> artifacts;
  for (const v1::ArtifactRef& ref : result->artifacts()) {
    auto info = objects_->Stat(ref.key());
    if (!info.ok()) {
      return fail(absl::InternalError(absl::StrCat("stage '", stage.name(), "' reported artifact '",
                                                   ref.name(), "' but it is missing: ",
                                                   info.status().message())));
    }
    v1::Artifact a;
    a.set_name(ref.name());
    a.set_media_type(ref.media_type());
    a.set_size_bytes(info->size);
    a.set_sha256(info->sha256);
    a.set_stage(stage.name());
    artifacts.push_back(a);
  }
  Mutate(tenant, job_id, [&](v1::JobRecordData* d) {
    for (const auto& [k, v] : result->outputs()) {
      (*d->mutable_outputs())[absl::StrCat(stage.name(), ".", k)] = v;
    }
    for (size_t i = 0; i < artifacts.size(); ++i) {
      const v1::ArtifactRef& ref = result->artifacts(static_cast<int>(i));
      (*d->mutable_artifact_keys())[ref.name()] = ref.key();
      auto* list = d->mutable_job()->mutable_artifacts();
      bool replaced = false;
      for (auto& a : *list) {
        if (a.name() == ref.name()) {
          a = artifacts[i];
          replaced = true;
        }
      }
      if (!replaced) *list->Add() = artifacts[i];
    }
    v1::Stage* st = d->mutable_job()->mutable_stages(next);
    st->set_state(v1::STAGE_SUCCEEDED);
    st->set_fraction_done(1);
    st->set_message(result->message());
    *st->mutable_end_time() = TimeUtil::GetCurrentTime();
    UpdateJobProgress(d->mutable_job());
  }).IgnoreError();
  return true;
}

}  // namespace avatar

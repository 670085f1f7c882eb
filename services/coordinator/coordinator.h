// The job coordinator: creates CreateAvatar/TrackMotion jobs, runs each as a DAG of stages
// dispatched to worker services (WorkerPool), persists every transition in the JobStore so a
// restart resumes from the last finished stage, and serves job queries, watches, artifact
// downloads and deletions. Library code: the gRPC handlers in avatar_service_impl.cc are thin.
#ifndef AVATAR_SERVICES_COORDINATOR_COORDINATOR_H_
#define AVATAR_SERVICES_COORDINATOR_COORDINATOR_H_

#include <map>
#include <memory>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "avatar/v1/avatar_service.pb.h"
#include "avatar/v1/coordinator_store.pb.h"
#include "common/jobstore/job_store.h"
#include "common/objstore/object_store.h"
#include "common/util/cancel.h"
#include "services/coordinator/uploads.h"
#include "services/coordinator/worker_pool.h"

namespace avatar {

struct CoordinatorOptions {
  // Minimum seconds between persisted progress updates of a running stage.
  double progress_persist_interval_s = 0.2;
  // Most input videos per CreateAvatar job.
  int max_videos_per_job = 16;
  // Serve GetJob and WatchJob from an in-memory copy of every job record this coordinator
  // wrote or read, refreshed on each of its own updates. Valid because one coordinator owns
  // a job store (as deployed: one coordinator process per store); false reads the store on
  // every call.
  bool cache_jobs = true;
  // Jobs kept in that cache; beyond it, finished jobs are dropped first.
  int max_cached_jobs = 10000;

  absl::Status Validate() const;
};

struct ArtifactHandle {
  std::string key;
  ObjectInfo info;
};

class Coordinator {
 public:
  Coordinator(CoordinatorOptions options, JobStore* jobs, ObjectStore* objects,
              UploadManager* uploads, WorkerPool* workers);
  ~Coordinator();

  // Resumes every job left PENDING or RUNNING by a previous process.
  absl::Status Start();
  // Stops job runners; the running stages are cancelled and left to resume on restart.
  void Shutdown();

  absl::StatusOr<v1::Job> CreateAvatar(const std::string& tenant,
                                       const v1::CreateAvatarRequest& request);
  absl::StatusOr<v1::Job> TrackMotion(const std::string& tenant,
                                      const v1::TrackMotionRequest& request);
  absl::StatusOr<v1::Job> GetJob(const std::string& tenant, const std::string& job_id);
  absl::StatusOr<v1::Job> CancelJob(const std::string& tenant, const std::string& job_id);
  absl::StatusOr<v1::ListJobsResponse> ListJobs(const std::string& tenant,
                                                const v1::ListJobsRequest& request);
  // Returns the job once its stored version exceeds *version (or after `timeout`, or at
  // shutdown), updating *version. Start with *version = 0 to get the current state at once.
  absl::StatusOr<v1::Job> WaitForChange(const std::string& tenant, const std::string& job_id,
                                        int64_t* version, absl::Duration timeout);
  absl::StatusOr<ArtifactHandle> GetArtifact(const std::string& tenant,
                                             const std::string& job_id,
                                             const std::string& artifact_name);
  absl::StatusOr<int64_t> DeleteAvatar(const std::string& tenant, const std::string& avatar_id);
  bool shutting_down() const;

 private:
  struct JobState;  // a loaded record + its decoded data
  absl::StatusOr<v1::Job> CreateJob(const std::string& tenant, v1::JobRecordData data,
                                    const std::string& fingerprint);
  absl::StatusOr<JobState> Load(const std::string& tenant, const std::string& job_id);
  // Read-modify-write with retry on version conflicts; notifies watchers.
  absl::StatusOr<v1::Job> Mutate(const std::string& tenant, const std::string& job_id,
                                 const std::function<void(v1::JobRecordData*)>& fn);
  void Launch(const std::string& tenant, const std::string& job_id);
  void RunJob(const std::string& tenant, const std::string& job_id);
  // One step of a job: runs its next stage. Returns false when the runner should stop.
  bool Step(const std::string& tenant, const std::string& job_id, CancelToken* cancel);
  void Notify();
  // The job cache (see CoordinatorOptions::cache_jobs).
  struct CachedJob {
    std::string tenant;
    int64_t version = 0;
    std::shared_ptr<const v1::Job> job;
  };
  void CachePut(const std::string& tenant, const std::string& job_id, int64_t version,
                const v1::Job& job);
  // The cached job, or loaded from the store (and cached) on a miss.
  absl::StatusOr<CachedJob> GetCached(const std::string& tenant, const std::string& job_id);

  CoordinatorOptions options_;
  JobStore* jobs_;
  ObjectStore* objects_;
  UploadManager* uploads_;
  WorkerPool* workers_;

  mutable absl::Mutex mu_;
  bool shutting_down_ ABSL_GUARDED_BY(mu_) = false;
  int64_t change_counter_ ABSL_GUARDED_BY(mu_) = 0;
  // Jobs with a live runner thread (detached; each erases itself when done).
  std::map<std::string, std::shared_ptr<CancelToken>> runners_ ABSL_GUARDED_BY(mu_);
  mutable absl::Mutex cache_mu_;
  absl::flat_hash_map<std::string, CachedJob> cache_ ABSL_GUARDED_BY(cache_mu_);
};

}  // namespace avatar

#endif  // AVATAR_SERVICES_COORDINATOR_COORDINATOR_H_

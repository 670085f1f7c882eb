// Assembles avatard's gRPC servers: every service in one process (--mode=all, the embedded
// default) or one service per process with peer addresses (distributed). Also used
// in-process by avatarctl (no --server) and by integration tests.
#ifndef AVATAR_SERVICES_AVATARD_SERVER_H_
#define AVATAR_SERVICES_AVATARD_SERVER_H_

#include <functional>
#include <map>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/util/cancel.h"
#include "services/coordinator/coordinator.h"

namespace avatar {

struct ServerOptions {
  // "all", "coordinator", "ingestion", "training", "appearance" or "motion".
  std::string mode = "all";
  // Listen address. The embedded default is loopback only; port 0 picks a free port.
  std::string listen = "127.0.0.1:0";
  // Root of the filesystem object store and the SQLite job store (mode all/coordinator);
  // workers in distributed mode use it for the object store and scratch space.
  std::string data_dir;
  // Job store of mode all/coordinator: empty keeps the embedded SQLite file
  // <data_dir>/jobs.sqlite; a postgresql:// (or postgres://) URI uses the shared PostgreSQL
  // store (common/jobstore/postgres_job_store.h) in schema job_store_schema, so a replacement
  // coordinator on another host resumes the same jobs. One coordinator per schema at a time:
  // each resumes every running job it finds when it starts. The password can come from
  // PGPASSWORD or ~/.pgpass instead of the URI.
  // A coordinator on PostgreSQL holds an exclusive lease on its schema (an advisory lock on
  // a session of its own): a second one fails to start with FAILED_PRECONDITION naming the
  // holder (unless it is a standby, below), and one whose lease session breaks shuts down (shutdown_reason) rather than risk
  // running jobs a replacement has taken over.
  std::string job_store;
  std::string job_store_schema = "avatar";
  // Coordinator on PostgreSQL: a hot standby. While another coordinator holds the schema's
  // lease (or the database cannot be reached), StartAvatarServer waits for it, trying every
  // standby_poll_s, instead of failing; it opens no port and runs nothing until it holds the
  // lease, then starts like a fresh coordinator and resumes the running jobs. `cancel` ends
  // the wait with CANCELLED (avatard: SIGTERM); `on_standby` hears why it waits, each time
  // that changes. Both are optional and not owned.
  bool standby = false;
  double standby_poll_s = 1;
  const CancelToken* cancel = nullptr;
  std::function<void(const absl::Status&)> on_standby;
  // Object store: empty keeps the filesystem store under <data_dir>/objects (in distributed
  // mode the coordinator's, served to workers by its StorageService). "s3://BUCKET[/PREFIX]"
  // keeps the bytes in that bucket at s3_endpoint (credentials from AWS_ACCESS_KEY_ID and
  // AWS_SECRET_ACCESS_KEY) and their catalog in the PostgreSQL job_store (schema
  // job_store_schema), in every mode: workers then read and write the bucket themselves and
  // need job_store too, but no storage_address.
  std::string object_store;
  std::string s3_endpoint = "https://s3.amazonaws.com";
  std::string s3_region = "us-east-1";
  // With an s3:// object_store, the coordinator deletes blobs that no catalog row names (an
  // upload whose publish never happened: the process died, or the catalog's reply was lost)
  // once they are orphan_min_age_s old, every orphan_sweep_interval_s (0: never). Workers
  // never sweep. Each pass that deletes something or fails writes one line to stderr.
  double orphan_sweep_interval_s = 6 * 3600;
  double orphan_min_age_s = 24 * 3600;
  // Coordinator only, distributed mode: worker addresses by type
  // ("ingestion" -> "host:port", ...). Types left out run in-process.
  std::map<std::string, std::string> worker_addresses;
  // Distributed mode: shared secret every internal RPC (workers, storage) must carry as
  // "authorization: Bearer <token>". Required unless mode is "all".
  std::string internal_token;
  // Worker modes: address of the coordinator, whose StorageService holds the objects.
  std::string storage_address;
  // File of "<token> <tenant>" lines; empty disables auth (single tenant "default").
  std::string auth_tokens_file;
  // PEM files; both empty means plaintext.
  std::string tls_cert_file;
  std::string tls_key_file;
  // Upload limit in bytes (default 2 GiB).
  int64_t max_upload_bytes = int64_t{2} << 30;
  // Concurrency per worker type on this host (training is heavy: 1).
  int ingestion_concurrency = 2;
  int training_concurrency = 1;
  int appearance_concurrency = 1;
  int motion_concurrency = 1;
  // Deepfake training steps of a CreateAvatar job that does not set train_steps, and the
  // wall-clock cap of one train stage (seconds, 0: none).
  int default_train_steps = 1000;
  // Coordinator settings (job cache, limits); see services/coordinator/coordinator.h.
  CoordinatorOptions coordinator;
  double max_train_wall_s = 600;
  // Per-stage deadline in seconds (0: none).
  double stage_deadline_s = 3 * 3600;
  // Retries of a stage on UNAVAILABLE, with exponential backoff from retry_backoff_s.
  int max_stage_attempts = 4;
  double retry_backoff_s = 0.5;

  absl::Status Validate() const;
};

// A running server (or set of servers in one process). Destruction = Shutdown().
class AvatarServer {
 public:
  virtual ~AvatarServer() = default;
  // "127.0.0.1:PORT" the public (or worker) service listens on.
  virtual const std::string& address() const = 0;
  // Stops accepting RPCs, cancels/checkpoints running stages, persists state, returns when
  // everything has stopped. Idempotent.
  virtual void Shutdown() = 0;
  // Blocks until Shutdown() is called from another thread or a signal handler, or the server
  // shuts itself down (see shutdown_reason).
  virtual void Wait() = 0;
  // After Wait: OK for a requested shutdown; UNAVAILABLE when the server stopped on its own
  // (a coordinator on PostgreSQL that lost its lease on the job store, so that another
  // coordinator may be running its jobs).
  virtual absl::Status shutdown_reason() const = 0;
};

absl::StatusOr<std::unique_ptr<AvatarServer>> StartAvatarServer(const ServerOptions& options);

}  // namespace avatar

#endif  // AVATAR_SERVICES_AVATARD_SERVER_H_

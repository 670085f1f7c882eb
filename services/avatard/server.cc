#include "services/avatard/server.h"

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <iostream>

#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/notification.h"
#include "common/jobstore/postgres_job_store.h"
#include "common/jobstore/sqlite_job_store.h"
#include "common/objstore/fs_object_store.h"
#include "common/objstore/s3_object_store.h"
#include "common/postgres/pg_lease.h"
#include "common/rpc/auth.h"
#include "common/rpc/server_util.h"
#include "common/util/status_macros.h"
#include "services/appearance/appearance_stages.h"
#include "services/coordinator/avatar_service_impl.h"
#include "services/coordinator/coordinator.h"
#include "services/ingestion/ingestion_stages.h"
#include "services/motion/motion_stages.h"
#include "services/stage/worker_service.h"
#include "services/storage/storage_service.h"
#include "services/training/training_stages.h"

namespace avatar {
namespace {

// "s3://BUCKET[/PREFIX]" -> bucket and blob prefix ("" or ending in '/').
bool ParseS3Url(const std::string& url, std::string* bucket, std::string* prefix) {
  absl::string_view rest = url;
  if (!absl::ConsumePrefix(&rest, "s3://") || rest.empty()) return false;
  const size_t slash = rest.find('/');
  *bucket = std::string(rest.substr(0, slash));
  *prefix = slash == absl::string_view::npos ? "" : std::string(rest.substr(slash + 1));
  if (!prefix->empty() && prefix->back() != '/') prefix->push_back('/');
  return !bucket->empty();
}

// The S3 store; a coordinator's (never a worker's) sweeps the bucket for orphaned blobs.
absl::StatusOr<std::unique_ptr<ObjectStore>> OpenS3Store(const ServerOptions& o,
                                                        bool worker_mode) {
  S3ObjectStoreOptions so;
  if (!worker_mode) {
    so.orphan_sweep_interval_s = o.orphan_sweep_interval_s;
    so.orphan_min_age_s = o.orphan_min_age_s;
    so.on_orphan_sweep = [](const absl::StatusOr<OrphanSweepStats>& r) {
      if (!r.ok()) {
        std::cerr << "avatard: orphan sweep: " << r.status() << "\n";
      } else if (r->deleted > 0 || r->failed > 0) {
        std::cerr << "avatard: orphan sweep deleted " << r->deleted << " blobs ("
                  << r->deleted_bytes << " bytes) of " << r->blobs << "; " << r->failed
                  << " deletes failed\n";
      }
    };
  }
  ParseS3Url(o.object_store, &so.s3.bucket, &so.blob_prefix);
  so.s3.endpoint = o.s3_endpoint;
  so.s3.region = o.s3_region;
  so.catalog_conninfo = o.job_store;
  so.catalog_schema = o.job_store_schema;
  return OpenS3ObjectStore(so);
}

bool IsWorkerMode(const std::string& mode, WorkerType* type) {
  return ParseWorkerType(mode, type);
}

class ServerImpl : public AvatarServer {
 public:
  // Members go in reverse order: the RPC server, services, coordinator and stores first, then
  // the lease (a standby may take over the moment it is free and open the same stores), then
  // the mutexes its watchdog's LeaseLost uses.
  ~ServerImpl() override { Shutdown(); }

  const std::string& address() const override { return address_; }

  void Shutdown() override {
    absl::MutexLock lock(&mu_);
    if (shut_down_) return;
    shut_down_ = true;
    // Order: stop job runners (running stages are cancelled and stay resumable), then the
    // RPC server (waits for in-flight handlers), then storage.
    if (coordinator_) coordinator_->Shutdown();
    if (server_) server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(10));
    if (server_) server_->Wait();
    done_.Notify();
  }

  void Wait() override { done_.WaitForNotification(); }

  // The lease watchdog's callback: record why, and stop once Init is done (Init itself
  // fails if it sees the reason first).
  void LeaseLost() {
    {
      absl::MutexLock lock(&reason_mu_);
      shutdown_reason_ = absl::UnavailableError(
          "lost the coordinator's lease on the PostgreSQL job store (its session broke); "
          "stopped so that no two coordinators run the same jobs. Restart it once the "
          "database is reachable");
    }
    if (initialized_) Shutdown();
  }

  absl::Status shutdown_reason() const override {
    absl::MutexLock lock(&reason_mu_);
    return shutdown_reason_;
  }

  absl::Status Init(const ServerOptions& o) {
    std::error_code ec;
    std::filesystem::create_directories(o.data_dir, ec);
    if (ec) {
      return absl::FailedPreconditionError(
          absl::StrCat("cannot create data_dir ", o.data_dir, ": ", ec.message()));
    }
    WorkerType only;
    const bool worker_mode = IsWorkerMode(o.mode, &only);
    // A coordinator takes its lease before it opens anything, so that a standby touches no
    // store until it is the only coordinator.
    if (!worker_mode && !o.job_store.empty()) {
      pg::LeaseOptions lease;
      lease.conninfo = o.job_store;
      lease.name = absl::StrCat("avatar coordinator: schema ", o.job_store_schema);
      char host[256] = {0};
      ::gethostname(host, sizeof(host) - 1);
      lease.holder = absl::StrCat("avatard coordinator on ", host, " pid ", ::getpid());
      if (o.standby) {
        pg::LeaseWaitOptions wait;
        wait.poll_s = o.standby_poll_s;
        wait.cancel = o.cancel;
        wait.on_wait = o.on_standby;
        ASSIGN_OR_RETURN(lease_,
                         pg::Lease::AcquireWhenFree(lease, [this] { LeaseLost(); }, wait));
      } else {
        ASSIGN_OR_RETURN(lease_, pg::Lease::Acquire(lease, [this] { LeaseLost(); }));
      }
    }
    if (!o.object_store.empty()) {
      ASSIGN_OR_RETURN(objects_, OpenS3Store(o, worker_mode));
    } else if (worker_mode) {
      // Workers on their own host use the coordinator's store over gRPC.
      grpc::ChannelArguments args;
      args.SetMaxReceiveMessageSize(8 << 20);
      objects_ = NewRemoteObjectStore(
          grpc::CreateCustomChannel(o.storage_address, grpc::InsecureChannelCredentials(), args),
          o.internal_token);
    } else {
      FsObjectStoreOptions fs;
      fs.root = (std::filesystem::path(o.data_dir) / "objects").string();
      ASSIGN_OR_RETURN(objects_, NewFsObjectStore(fs));
    }
    const std::string scratch = (std::filesystem::path(o.data_dir) / "scratch").string();
    std::filesystem::create_directories(scratch, ec);

    EnableHealthAndReflection();
    grpc::ServerBuilder builder;
    ASSIGN_OR_RETURN(auto creds, MakeServerCredentials(o.tls_cert_file, o.tls_key_file));
    int port = 0;
    builder.AddListeningPort(o.listen, creds, &port);
    builder.SetMaxReceiveMessageSize(8 << 20);

    WorkerOptions wopts;
    wopts.scratch_root = scratch;
    wopts.internal_token = o.internal_token;
    // Worker services hosted by this process: all of them in mode "all", the types without a
    // peer address in mode "coordinator", one in a worker mode.
    std::array<bool, kNumWorkerTypes> hosted{};
    for (int i = 0; i < kNumWorkerTypes; ++i) {
      const WorkerType t = static_cast<WorkerType>(i);
      hosted[i] = worker_mode ? t == only
                              : o.mode == "all" || !o.worker_addresses.count(WorkerTypeName(t));
    }
    if (hosted[static_cast<int>(WorkerType::kIngestion)]) {
      auto reg = std::make_unique<StageRegistry>();
      RegisterIngestionStages(IngestionStageOptions{}, reg.get());
      ingestion_ = std::make_unique<StageWorkerService<v1::IngestionService>>(std::move(reg),
                                                                             objects_.get(), wopts);
      builder.RegisterService(ingestion_.get());
    }
    if (hosted[static_cast<int>(WorkerType::kTraining)]) {
      auto reg = std::make_unique<StageRegistry>();
      TrainingStageOptions topts;
      topts.default_steps = o.default_train_steps;
      topts.max_wall_s = o.max_train_wall_s;
      RegisterTrainingStages(topts, reg.get());
      training_ = std::make_unique<StageWorkerService<v1::TrainingService>>(std::move(reg),
                                                                           objects_.get(), wopts);
      builder.RegisterService(training_.get());
    }
    if (hosted[static_cast<int>(WorkerType::kAppearance)]) {
      auto reg = std::make_unique<StageRegistry>();
      RegisterAppearanceStages(AppearanceStageOptions{}, reg.get());
      appearance_ = std::make_unique<StageWorkerService<v1::AppearanceService>>(
          std::move(reg), objects_.get(), wopts);
      builder.RegisterService(appearance_.get());
    }
    if (hosted[static_cast<int>(WorkerType::kMotion)]) {
      auto reg = std::make_unique<StageRegistry>();
      RegisterMotionStages(MotionStageOptions{}, reg.get());
      motion_ = std::make_unique<StageWorkerService<v1::MotionService>>(std::move(reg),
                                                                       objects_.get(), wopts);
      builder.RegisterService(motion_.get());
    }

    if (!worker_mode) {
      if (o.job_store.empty()) {
        SqliteJobStoreOptions js;
        js.path = (std::filesystem::path(o.data_dir) / "jobs.sqlite").string();
        ASSIGN_OR_RETURN(jobs_, OpenSqliteJobStore(js));
      } else {
        PostgresJobStoreOptions js;
        js.conninfo = o.job_store;
        js.schema = o.job_store_schema;
        ASSIGN_OR_RETURN(jobs_, OpenPostgresJobStore(js));
      }
      UploadOptions uo;
      uo.max_upload_bytes = o.max_upload_bytes;
      uo.scratch_dir = scratch;
      uo.probe.max_bytes = o.max_upload_bytes;
      RETURN_IF_ERROR(uo.Validate());
      uploads_ = std::make_unique<UploadManager>(uo, jobs_.get(), objects_.get());
      WorkerPoolOptions wp;
      wp.concurrency = {o.ingestion_concurrency, o.training_concurrency, o.appearance_concurrency,
                        o.motion_concurrency};
      wp.stage_deadline_s = o.stage_deadline_s;
      wp.max_attempts = o.max_stage_attempts;
      wp.retry_backoff_s = o.retry_backoff_s;
      wp.internal_token = o.internal_token;
      pool_ = std::make_unique<WorkerPool>(wp);
      coordinator_ = std::make_unique<Coordinator>(o.coordinator, jobs_.get(),
                                                   objects_.get(), uploads_.get(), pool_.get());
      TokenAuthenticator auth;
      if (!o.auth_tokens_file.empty()) {
        ASSIGN_OR_RETURN(auth, TokenAuthenticator::FromFile(o.auth_tokens_file));
      }
      service_ = std::make_unique<AvatarServiceImpl>(coordinator_.get(), uploads_.get(),
                                                     objects_.get(), std::move(auth));
      builder.RegisterService(service_.get());
      if (o.mode == "coordinator") {
        storage_ = std::make_unique<StorageServiceImpl>(objects_.get(), o.internal_token);
        builder.RegisterService(storage_.get());
      }
    }

    server_ = builder.BuildAndStart();
    if (server_ == nullptr || port == 0) {
      return absl::UnavailableError(absl::StrCat("cannot listen on ", o.listen,
                                                 " (address in use or invalid?)"));
    }
    std::string host = o.listen.substr(0, o.listen.rfind(':'));
    address_ = absl::StrCat(host, ":", port);

    if (coordinator_) {
      for (int i = 0; i < kNumWorkerTypes; ++i) {
        const WorkerType t = static_cast<WorkerType>(i);
        if (hosted[i]) {
          // In-process workers are still reached through a gRPC channel, exactly like remote
          // ones.
          grpc::ChannelArguments args;
          args.SetMaxReceiveMessageSize(8 << 20);
          pool_->SetChannel(t, server_->InProcessChannel(args));
        } else {
          // Cluster-internal traffic: plaintext on the private network, authenticated by
          // the internal token.
          pool_->SetChannel(t, grpc::CreateChannel(o.worker_addresses.at(WorkerTypeName(t)),
                                                   grpc::InsecureChannelCredentials()));
        }
      }
      RETURN_IF_ERROR(coordinator_->Start());
    }
    // A lease lost while starting fails the start; after this, LeaseLost shuts down.
    initialized_ = true;
    return shutdown_reason();
  }

 private:
  mutable absl::Mutex reason_mu_;
  absl::Status shutdown_reason_ ABSL_GUARDED_BY(reason_mu_);
  std::atomic<bool> initialized_{false};
  absl::Mutex mu_;
  bool shut_down_ = false;
  absl::Notification done_;
  std::string address_;
  // The coordinator's lease on a PostgreSQL job store (null otherwise). Declared before what
  // it guards, so that it is released after them.
  std::unique_ptr<pg::Lease> lease_;
  std::unique_ptr<ObjectStore> objects_;
  std::unique_ptr<JobStore> jobs_;
  std::unique_ptr<UploadManager> uploads_;
  std::unique_ptr<WorkerPool> pool_;
  std::unique_ptr<Coordinator> coordinator_;
  std::unique_ptr<AvatarServiceImpl> service_;
  std::unique_ptr<StorageServiceImpl> storage_;
  std::unique_ptr<grpc::Service> ingestion_, training_, appearance_, motion_;
  std::unique_ptr<grpc::Server> server_;
};

}  // namespace

absl::Status ServerOptions::Validate() const {
  static const char* kModes[] = {"all", "coordinator", "ingestion", "training", "appearance",
                                 "motion"};
  bool ok = false;
  for (const char* m : kModes) ok |= mode == m;
  if (!ok) {
    return absl::InvalidArgumentError(absl::StrCat(
        "mode '", mode, "' is not one of all, coordinator, ingestion, training, appearance, motion"));
  }
  if (data_dir.empty()) return absl::InvalidArgumentError("data_dir is required");
  if (listen.find(':') == std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat("listen address '", listen, "' needs HOST:PORT"));
  }
  for (const auto& [type, addr] : worker_addresses) {
    WorkerType t;
    if (!ParseWorkerType(type, &t)) {
      return absl::InvalidArgumentError(absl::StrCat("unknown worker type '", type, "'"));
    }
    if (addr.empty()) return absl::InvalidArgumentError(absl::StrCat("empty address for ", type));
  }
  if (mode == "all" && !worker_addresses.empty()) {
    return absl::InvalidArgumentError("mode 'all' runs every worker in-process; drop the peers");
  }
  WorkerType t;
  if (mode != "all" && internal_token.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "mode '", mode, "' is distributed: set an internal token shared by all hosts"));
  }
  if (ParseWorkerType(mode, &t) && storage_address.empty() && object_store.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("mode '", mode, "' needs the coordinator's address for storage"));
  }
  if (!job_store.empty() && !IsPostgresConninfo(job_store)) {
    return absl::InvalidArgumentError(
        "job_store must be empty (SQLite under data_dir) or a postgresql:// URI");
  }
  const bool worker = ParseWorkerType(mode, &t);
  if (!object_store.empty()) {
    std::string bucket, prefix;
    if (!ParseS3Url(object_store, &bucket, &prefix)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "object_store '", object_store, "' must be empty (files under data_dir) or s3://BUCKET[/PREFIX]"));
    }
    if (job_store.empty()) {
      return absl::InvalidArgumentError(
          "object_store s3://... keeps its catalog in PostgreSQL: set job_store to a "
          "postgresql:// URI (on workers too)");
    }
  } else if (worker && !job_store.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "mode '", mode, "' keeps no job records; give job_store to the coordinator (workers "
        "need it only with an s3:// object_store)"));
  }
  if (standby && (worker || job_store.empty())) {
    return absl::InvalidArgumentError(
        "standby is for a coordinator on a PostgreSQL job_store (the lease it waits for lives "
        "there); a SQLite store has one coordinator by construction");
  }
  if (!(orphan_sweep_interval_s >= 0) || !(orphan_min_age_s >= 0)) {
    return absl::InvalidArgumentError("orphan_sweep_interval_s and orphan_min_age_s must be >= 0");
  }
  if (standby && !(standby_poll_s > 0)) {
    return absl::InvalidArgumentError("standby_poll_s must be > 0");
  }
  if (max_upload_bytes <= 0) return absl::InvalidArgumentError("max_upload_bytes must be > 0");
  if (ingestion_concurrency < 1 || training_concurrency < 1 || appearance_concurrency < 1 ||
      motion_concurrency < 1) {
    return absl::InvalidArgumentError("worker concurrency limits must be >= 1");
  }
  if (default_train_steps < 1) return absl::InvalidArgumentError("default_train_steps must be >= 1");
  if (max_train_wall_s < 0) return absl::InvalidArgumentError("max_train_wall_s must be >= 0");
  if (max_stage_attempts < 1) return absl::InvalidArgumentError("max_stage_attempts must be >= 1");
  if (stage_deadline_s < 0 || retry_backoff_s < 0) {
    return absl::InvalidArgumentError("stage_deadline_s and retry_backoff_s must be >= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<AvatarServer>> StartAvatarServer(const ServerOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  auto server = std::make_unique<ServerImpl>();
  RETURN_IF_ERROR(server->Init(options));
  return std::unique_ptr<AvatarServer>(std::move(server));
}

}  // namespace avatar

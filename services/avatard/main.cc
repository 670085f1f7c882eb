// avatard: the avatar capture backend. --mode=all runs every service in one process (the
// embedded default); --mode=<service> runs one service for a distributed deployment.
#include <atomic>
#include <csignal>
#include <fstream>
#include <iostream>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_split.h"
#include "common/rpc/grpc_status.h"
#include "common/util/allocator.h"
#include "common/util/torch_cpu_cache.h"
#include "services/avatard/server.h"

ABSL_FLAG(std::string, mode, "all",
          "all | coordinator | ingestion | training | appearance | motion");
ABSL_FLAG(std::string, listen, "127.0.0.1:50051",
          "HOST:PORT to listen on (loopback by default; 0.0.0.0:PORT to serve the network)");
ABSL_FLAG(std::string, data_dir, "", "object store, job database and scratch (required)");
ABSL_FLAG(std::string, job_store, "",
          "coordinator/all: empty = SQLite in data_dir; postgresql://USER@HOST:PORT/DB = the "
          "shared PostgreSQL job store (password from the URI, PGPASSWORD or ~/.pgpass); "
          "workers: the object catalog's database with --object_store=s3://...");
ABSL_FLAG(std::string, job_store_schema, "avatar",
          "PostgreSQL schema of the job store (created if missing)");
ABSL_FLAG(bool, standby, false,
          "coordinator on a PostgreSQL --job_store: a hot standby. While another coordinator "
          "holds the schema's lease, wait (no port open, nothing run) and take over, resuming "
          "its running jobs, within ~1 s of its exit");
ABSL_FLAG(std::string, object_store, "",
          "empty = files under data_dir; s3://BUCKET[/PREFIX] = that S3 bucket (credentials "
          "from AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY), catalog in --job_store (every mode)");
ABSL_FLAG(std::string, s3_endpoint, "https://s3.amazonaws.com",
          "S3 endpoint for --object_store=s3://... (e.g. http://minio:9000)");
ABSL_FLAG(std::string, s3_region, "us-east-1", "S3 region (SigV4 signing scope)");
ABSL_FLAG(double, orphan_sweep_interval_s, avatar::ServerOptions().orphan_sweep_interval_s,
          "coordinator with --object_store=s3://...: seconds between sweeps deleting blobs no "
          "catalog row names (0: never)");
ABSL_FLAG(double, orphan_min_age_s, avatar::ServerOptions().orphan_min_age_s,
          "orphan sweep: blobs younger than this are kept (an upload may not be published yet)");
ABSL_FLAG(std::string, peers, "",
          "coordinator mode: worker addresses, e.g. ingestion=h1:50052,training=h2:50053");
ABSL_FLAG(std::string, internal_token_file, "",
          "distributed modes: file holding the shared secret of internal RPCs (required)");
ABSL_FLAG(std::string, storage, "",
          "worker modes: coordinator HOST:PORT whose StorageService holds the objects");
ABSL_FLAG(std::string, auth_tokens, "", "file of '<token> <tenant>' lines; enables auth");
ABSL_FLAG(std::string, tls_cert, "", "PEM certificate chain for TLS");
ABSL_FLAG(std::string, tls_key, "", "PEM private key for TLS");
ABSL_FLAG(int64_t, max_upload_bytes, int64_t{2} << 30, "largest accepted upload");
ABSL_FLAG(int, training_concurrency, 1, "training stages at once on this host");
ABSL_FLAG(int, default_train_steps, 1000, "deepfake steps when a job does not set train_steps");
ABSL_FLAG(double, stage_deadline_s, 3 * 3600, "deadline of one stage dispatch");
ABSL_FLAG(int64_t, malloc_trim_threshold_mb, 64,
          "free heap per malloc arena kept mapped instead of returned to the kernel (0: "
          "glibc's defaults; see common/util/allocator.h)");
ABSL_FLAG(int64_t, malloc_mmap_threshold_mb, 32,
          "blocks at least this large get their own mmap (<= 32, <= the trim threshold)");

ABSL_FLAG(int64_t, torch_cpu_cache_mb, 4096,
          "free tensor memory kept for reuse by libtorch's CPU allocator (0: libtorch's "
          "default allocator, malloc per tensor; see common/util/torch_cpu_cache.h)");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("avatard --data_dir=DIR [--mode=all] [--listen=HOST:PORT]");
  absl::ParseCommandLine(argc, argv);

  avatar::AllocatorOptions allocator;
  const int64_t trim_mb = absl::GetFlag(FLAGS_malloc_trim_threshold_mb);
  const int64_t mmap_mb = absl::GetFlag(FLAGS_malloc_mmap_threshold_mb);
  if (trim_mb < 0 || trim_mb >= 2048 || mmap_mb < 0 || mmap_mb >= 2048) {
    std::cerr << "INVALID_ARGUMENT: --malloc_trim_threshold_mb and --malloc_mmap_threshold_mb "
                 "must be in [0, 2048)\n";
    return 1;
  }
  allocator.trim_threshold_bytes = trim_mb << 20;
  allocator.mmap_threshold_bytes = mmap_mb << 20;
  if (absl::Status st = avatar::ConfigureAllocator(allocator);
      !st.ok() && st.code() != absl::StatusCode::kUnimplemented) {
    std::cerr << avatar::StatusCodeName(st.code()) << ": --malloc_*: " << st.message() << "\n";
    return 1;
  }

  if (const int64_t cache_mb = absl::GetFlag(FLAGS_torch_cpu_cache_mb); cache_mb < 0) {
    std::cerr << "INVALID_ARGUMENT: --torch_cpu_cache_mb must be >= 0\n";
    return 1;
  } else if (cache_mb > 0) {
    avatar::TorchCpuCacheOptions cache;
    cache.max_cached_bytes = cache_mb << 20;
    if (absl::Status st = avatar::InstallTorchCpuCache(cache); !st.ok()) {
      std::cerr << avatar::StatusCodeName(st.code()) << ": --torch_cpu_cache_mb: "
                << st.message() << "\n";
      return 1;
    }
  }

  avatar::ServerOptions options;
  options.mode = absl::GetFlag(FLAGS_mode);
  options.listen = absl::GetFlag(FLAGS_listen);
  options.data_dir = absl::GetFlag(FLAGS_data_dir);
  options.job_store = absl::GetFlag(FLAGS_job_store);
  options.job_store_schema = absl::GetFlag(FLAGS_job_store_schema);
  options.orphan_sweep_interval_s = absl::GetFlag(FLAGS_orphan_sweep_interval_s);
  options.orphan_min_age_s = absl::GetFlag(FLAGS_orphan_min_age_s);
  options.object_store = absl::GetFlag(FLAGS_object_store);
  options.s3_endpoint = absl::GetFlag(FLAGS_s3_endpoint);
  options.s3_region = absl::GetFlag(FLAGS_s3_region);
  options.auth_tokens_file = absl::GetFlag(FLAGS_auth_tokens);
  options.tls_cert_file = absl::GetFlag(FLAGS_tls_cert);
  options.tls_key_file = absl::GetFlag(FLAGS_tls_key);
  options.max_upload_bytes = absl::GetFlag(FLAGS_max_upload_bytes);
  options.training_concurrency = absl::GetFlag(FLAGS_training_concurrency);
  options.stage_deadline_s = absl::GetFlag(FLAGS_stage_deadline_s);
  options.default_train_steps = absl::GetFlag(FLAGS_default_train_steps);
  options.storage_address = absl::GetFlag(FLAGS_storage);
  if (const std::string f = absl::GetFlag(FLAGS_internal_token_file); !f.empty()) {
    std::ifstream in(f);
    std::getline(in, options.internal_token);
    if (!in) {
      std::cerr << "INVALID_ARGUMENT: cannot read --internal_token_file " << f << "\n";
      return 1;
    }
  }
  for (absl::string_view peer : absl::StrSplit(absl::GetFlag(FLAGS_peers), ',', absl::SkipEmpty())) {
    std::pair<std::string, std::string> kv = absl::StrSplit(peer, absl::MaxSplits('=', 1));
    options.worker_addresses[kv.first] = kv.second;
  }

  // Block SIGTERM/SIGINT in every thread; one thread waits for them and shuts down cleanly,
  // or ends a standby's wait for the lease when the server has not started yet.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  avatar::CancelToken stop;
  std::atomic<avatar::AvatarServer*> running{nullptr};
  std::thread waiter([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    std::cerr << "avatard: signal " << sig << ", shutting down\n";
    stop.Cancel();
    if (avatar::AvatarServer* s = running.load()) s->Shutdown();
  });
  waiter.detach();

  options.standby = absl::GetFlag(FLAGS_standby);
  options.cancel = &stop;
  options.on_standby = [](const absl::Status& why) {
    std::cerr << "avatard: standing by: " << why.message() << "\n";
  };
  auto server = avatar::StartAvatarServer(options);
  if (!server.ok()) {
    std::cerr << avatar::StatusCodeName(server.status().code()) << ": "
              << server.status().message() << "\n";
    return server.status().code() == absl::StatusCode::kCancelled && stop.cancelled() ? 0 : 1;
  }
  std::cerr << "avatard (" << options.mode << ") listening on " << (*server)->address() << "\n";
  running.store(server->get());
  if (stop.cancelled()) (*server)->Shutdown();  // a signal that came while it started
  (*server)->Wait();
  running.store(nullptr);
  if (absl::Status reason = (*server)->shutdown_reason(); !reason.ok()) {
    std::cerr << "avatard: " << avatar::StatusCodeName(reason.code()) << ": " << reason.message()
              << "\n";
    return 1;
  }
  return 0;
}

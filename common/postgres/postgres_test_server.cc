#include "common/postgres/postgres_test_server.h"

#include <libpq-fe.h>
#include <signal.h>
#include <stdlib.h>
#include <pwd.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"
#include "common/util/subprocess.h"

namespace avatar {
namespace {

namespace fs = std::filesystem;

// The newest /usr/lib/postgresql/<version>/bin that has initdb, or $AVATAR_PG_BINDIR.
absl::StatusOr<std::string> FindBindir() {
  if (const char* env = std::getenv("AVATAR_PG_BINDIR"); env != nullptr && *env != '\0') {
    return std::string(env);
  }
  int best = -1;
  std::string dir;
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator("/usr/lib/postgresql", ec)) {
    int version = 0;
    if (!absl::SimpleAtoi(e.path().filename().string(), &version)) continue;
    if (version > best && fs::exists(e.path() / "bin" / "initdb")) {
      best = version;
      dir = (e.path() / "bin").string();
    }
  }
  if (dir.empty()) {
    return absl::FailedPreconditionError(
        "no PostgreSQL server binaries (/usr/lib/postgresql/*/bin/initdb); run scripts/setup, "
        "which installs the postgresql package, or set AVATAR_PG_BINDIR");
  }
  return dir;
}

}  // namespace

absl::StatusOr<std::unique_ptr<PostgresTestServer>> PostgresTestServer::Start() {
  std::unique_ptr<PostgresTestServer> s(new PostgresTestServer());
  ASSIGN_OR_RETURN(s->bindir_, FindBindir());
  // As root the server runs as `postgres`, which must reach the data directory: /tmp, not a
  // $TMPDIR that may sit below root's own 0700 home.
  const fs::path base = ::geteuid() == 0 ? fs::path("/tmp") : fs::temp_directory_path();
  std::string pattern = (base / "avatar_pg_XXXXXX").string();
  if (::mkdtemp(pattern.data()) == nullptr) return absl::InternalError("mkdtemp failed");
  s->root_ = pattern;
  ::chmod(s->root_.c_str(), 0755);
  s->data_dir_ = s->root_ + "/data";
  ::mkdir(s->data_dir_.c_str(), 0700);
  const std::string log = s->root_ + "/server.log";
  if (::geteuid() == 0) {
    // PostgreSQL will not run as root; Debian's package creates the postgres user.
    const passwd* pw = ::getpwnam("postgres");
    if (pw == nullptr) {
      return absl::FailedPreconditionError(
          "running as root and there is no postgres user to run the test server as; run "
          "scripts/setup (the postgresql package creates it)");
    }
    s->run_as_ = "postgres";
    if (::chown(s->data_dir_.c_str(), pw->pw_uid, pw->pw_gid) != 0) {
      return absl::InternalError("cannot chown the test server's data directory");
    }
  }
  RETURN_IF_ERROR(RunProcess({s->bindir_ + "/initdb", "-D", s->data_dir_, "-U", "avatar",
                                   "-A", "trust", "-E", "UTF8", "--locale=C", "--no-sync"},
                                  s->run_as_, log));
  ASSIGN_OR_RETURN(s->port_, FreeLoopbackPort());
  RETURN_IF_ERROR(s->Launch());
  return s;
}

absl::Status PostgresTestServer::Launch() {
  const std::string log = root_ + "/server.log";
  ASSIGN_OR_RETURN(pid_, SpawnProcess({bindir_ + "/postgres", "-D", data_dir_, "-p",
                                absl::StrCat(port_), "-c", "listen_addresses=127.0.0.1", "-c",
                                "unix_socket_directories=", "-c", "fsync=off", "-c",
                                "synchronous_commit=off", "-c", "full_page_writes=off"},
                               run_as_, log));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    if (PQping(conninfo().c_str()) == PQPING_OK) return absl::OkStatus();
    if (!ProcessRunning(pid_)) {
      pid_ = -1;
      return absl::InternalError(absl::StrCat("postgres exited at start: ", FileTail(log)));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return absl::DeadlineExceededError(
      absl::StrCat("postgres did not accept connections within 60 s: ", FileTail(log)));
}

std::string PostgresTestServer::conninfo() const {
  return absl::StrCat("host=127.0.0.1 port=", port_, " user=avatar dbname=postgres");
}

absl::Status PostgresTestServer::Stop() {
  // SIGINT is PostgreSQL's fast shutdown: active connections are cut.
  absl::Status s = StopProcess(pid_, SIGINT, 30);
  pid_ = -1;
  return s;
}

absl::Status PostgresTestServer::Restart() {
  RETURN_IF_ERROR(Stop());
  return Launch();
}

PostgresTestServer::~PostgresTestServer() {
  Stop().IgnoreError();
  std::error_code ignored;
  if (!root_.empty()) fs::remove_all(root_, ignored);
}

}  // namespace avatar

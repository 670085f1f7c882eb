#include "common/postgres/postgres_test_server.h"

#include <fcntl.h>
#include <grp.h>
#include <libpq-fe.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"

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

absl::StatusOr<int> FreeLoopbackPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return absl::InternalError("socket() failed");
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    ::close(fd);
    return absl::InternalError("cannot bind a loopback port");
  }
  ::close(fd);
  return ntohs(addr.sin_port);
}

std::string Tail(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string s = ss.str();
  return s.size() > 2000 ? s.substr(s.size() - 2000) : s;
}

// fork + exec argv as `user` (empty: this user), stdout/stderr appended to log.
absl::StatusOr<pid_t> Spawn(const std::vector<std::string>& argv, const std::string& user,
                            const std::string& log) {
  uid_t uid = 0;
  gid_t gid = 0;
  if (!user.empty()) {
    const passwd* pw = ::getpwnam(user.c_str());
    if (pw == nullptr) return absl::FailedPreconditionError(absl::StrCat("no user ", user));
    uid = pw->pw_uid;
    gid = pw->pw_gid;
  }
  const int out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (out < 0) return absl::InternalError(absl::StrCat("cannot open ", log));
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(out);
    return absl::InternalError("fork failed");
  }
  if (pid == 0) {
    ::dup2(out, STDOUT_FILENO);
    ::dup2(out, STDERR_FILENO);
    if (!user.empty() &&
        (::setgroups(0, nullptr) != 0 || ::setgid(gid) != 0 || ::setuid(uid) != 0)) {
      ::_exit(126);
    }
    ::execv(args[0], args.data());
    ::_exit(127);
  }
  ::close(out);
  return pid;
}

absl::Status RunToCompletion(const std::vector<std::string>& argv, const std::string& user,
                             const std::string& log) {
  ASSIGN_OR_RETURN(pid_t pid, Spawn(argv, user, log));
  int status = 0;
  if (::waitpid(pid, &status, 0) != pid || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    return absl::InternalError(absl::StrCat(argv[0], " failed (status ", status, "): ",
                                            Tail(log)));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::unique_ptr<PostgresTestServer>> PostgresTestServer::Start() {
  std::unique_ptr<PostgresTestServer> s(new PostgresTestServer());
  ASSIGN_OR_RETURN(s->bindir_, FindBindir());
  std::string pattern = (fs::temp_directory_path() / "avatar_pg_XXXXXX").string();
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
  RETURN_IF_ERROR(RunToCompletion({s->bindir_ + "/initdb", "-D", s->data_dir_, "-U", "avatar",
                                   "-A", "trust", "-E", "UTF8", "--locale=C", "--no-sync"},
                                  s->run_as_, log));
  ASSIGN_OR_RETURN(s->port_, FreeLoopbackPort());
  RETURN_IF_ERROR(s->Launch());
  return s;
}

absl::Status PostgresTestServer::Launch() {
  const std::string log = root_ + "/server.log";
  ASSIGN_OR_RETURN(pid_, Spawn({bindir_ + "/postgres", "-D", data_dir_, "-p",
                                absl::StrCat(port_), "-c", "listen_addresses=127.0.0.1", "-c",
                                "unix_socket_directories=", "-c", "fsync=off", "-c",
                                "synchronous_commit=off", "-c", "full_page_writes=off"},
                               run_as_, log));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    if (PQping(conninfo().c_str()) == PQPING_OK) return absl::OkStatus();
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return absl::InternalError(absl::StrCat("postgres exited at start: ", Tail(log)));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return absl::DeadlineExceededError(
      absl::StrCat("postgres did not accept connections within 60 s: ", Tail(log)));
}

std::string PostgresTestServer::conninfo() const {
  return absl::StrCat("host=127.0.0.1 port=", port_, " user=avatar dbname=postgres");
}

absl::Status PostgresTestServer::Stop() {
  if (pid_ <= 0) return absl::OkStatus();
  ::kill(pid_, SIGINT);  // fast shutdown: active connections are cut
  int status = 0;
  for (int i = 0; i < 600; ++i) {
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return absl::OkStatus();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ::kill(pid_, SIGKILL);
  ::waitpid(pid_, &status, 0);
  pid_ = -1;
  return absl::DeadlineExceededError("postgres did not stop within 30 s; killed");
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

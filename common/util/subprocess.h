// Starting helper processes (the test servers: PostgreSQL, s3rver): fork + exec with
// stdout/stderr appended to a log file, optionally as another user (root dropping to a
// service account), and waiting for them.
#ifndef AVATAR_COMMON_UTIL_SUBPROCESS_H_
#define AVATAR_COMMON_UTIL_SUBPROCESS_H_

#include <sys/types.h>

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace avatar {

// Starts argv[0] (an absolute path) with argv; `user` empty runs as this user, otherwise
// (when root) as that user. FAILED_PRECONDITION if the user does not exist.
absl::StatusOr<pid_t> SpawnProcess(const std::vector<std::string>& argv, const std::string& user,
                                   const std::string& log_path);
// Runs to completion; INTERNAL with the log's tail unless it exits 0.
absl::Status RunProcess(const std::vector<std::string>& argv, const std::string& user,
                        const std::string& log_path);
// SIGTERM (or `signal`), then SIGKILL after timeout_s; reaps it. OK if it exited in time.
absl::Status StopProcess(pid_t pid, int signal, double timeout_s);
// True while pid has not exited (reaps it if it has).
bool ProcessRunning(pid_t pid);
// A loopback TCP port that was free a moment ago (for a helper server to listen on).
absl::StatusOr<int> FreeLoopbackPort();
// True once something accepts TCP connections on 127.0.0.1:port.
bool LoopbackPortAccepts(int port);
// The last max_bytes of a file (for error messages).
std::string FileTail(const std::string& path, size_t max_bytes = 2000);

}  // namespace avatar

#endif  // AVATAR_COMMON_UTIL_SUBPROCESS_H_

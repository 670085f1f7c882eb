#include "common/postgres/pg_lease.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/util/status_macros.h"

namespace avatar::pg {

Lease::Lease(Conn conn, LeaseOptions options, std::function<void()> on_lost)
    : conn_(std::move(conn)), options_(std::move(options)), on_lost_(std::move(on_lost)) {
  watchdog_ = std::thread([this] { Watch(); });
}

Lease::~Lease() {
  stop_.Notify();
  if (watchdog_.joinable()) watchdog_.join();
}

void Lease::Watch() {
  while (!stop_.WaitForNotificationWithTimeout(absl::Seconds(options_.check_interval_s))) {
    Result r(PQexec(conn_.get(), "SELECT 1"));
    if (!Ok(r)) {
      if (on_lost_) on_lost_();
      return;
    }
  }
}

namespace {

// A session of the lease's own. UNAVAILABLE if the server cannot be reached.
absl::StatusOr<Conn> Connect(const LeaseOptions& options) {
  const std::string timeout = absl::StrCat(options.connect_timeout_s);
  // Short TCP keepalives and a user timeout: over a silent network partition the holder
  // notices within ~10 s that its pings go unanswered, long before the server (on its own,
  // slower keepalives) drops the session and frees the lock for someone else.
  const char* keys[] = {"dbname",          "connect_timeout",     "application_name",
                        "keepalives",      "keepalives_idle",     "keepalives_interval",
                        "keepalives_count", "tcp_user_timeout",   nullptr};
  const char* values[] = {options.conninfo.c_str(), timeout.c_str(), options.holder.c_str(),
                          "1", "5", "2", "3", "10000", nullptr};
  Conn c(PQconnectdbParams(keys, values, /*expand_dbname=*/1));
  if (c == nullptr) return absl::ResourceExhaustedError("libpq could not allocate a connection");
  if (PQstatus(c.get()) != CONNECTION_OK) {
    return absl::UnavailableError(absl::StrCat("cannot take the lease \"", options.name, "\" on ",
                                               Describe(c.get()), ": ",
                                               PQerrorMessage(c.get())));
  }
  return c;
}

// Takes the advisory lock on c's session. FAILED_PRECONDITION naming the holder if another
// session has it; UNAVAILABLE (PgStatus) if the session broke.
absl::Status TryLock(PGconn* c, const LeaseOptions& options) {
  const char* params[] = {options.name.c_str()};
  Result r(PQexecParams(c, "SELECT pg_try_advisory_lock(hashtextextended($1, 0))", 1, nullptr,
                        params, nullptr, nullptr, 0));
  if (!Ok(r)) return PgStatus(c, r, absl::StrCat("taking the lease \"", options.name, "\""));
  if (std::string(PQgetvalue(r.get(), 0, 0)) == "t") return absl::OkStatus();
  // Who has it: the advisory lock's 64-bit key is (classid << 32) | objid in pg_locks.
  Result who(PQexecParams(
      c,
      "SELECT a.application_name, coalesce(host(a.client_addr), 'local'), a.backend_start"
      " FROM pg_locks l JOIN pg_stat_activity a ON a.pid = l.pid"
      " WHERE l.locktype = 'advisory' AND l.granted"
      " AND ((l.classid::bigint << 32) | l.objid::bigint) = hashtextextended($1, 0)",
      1, nullptr, params, nullptr, nullptr, 0));
  std::string holder = "another session";
  if (Ok(who) && PQntuples(who.get()) > 0) {
    holder = absl::StrCat("\"", PQgetvalue(who.get(), 0, 0), "\" from ",
                          PQgetvalue(who.get(), 0, 1), " since ", PQgetvalue(who.get(), 0, 2));
  }
  return absl::FailedPreconditionError(absl::StrCat(
      "the lease \"", options.name, "\" is held by ", holder, " on ", Describe(c),
      "; stop that process first (the lease is released when it exits)"));
}

}  // namespace

absl::StatusOr<std::unique_ptr<Lease>> Lease::Acquire(const LeaseOptions& options,
                                                      std::function<void()> on_lost) {
  ASSIGN_OR_RETURN(Conn c, Connect(options));
  RETURN_IF_ERROR(TryLock(c.get(), options));
  return std::unique_ptr<Lease>(new Lease(std::move(c), options, std::move(on_lost)));
}

absl::StatusOr<std::unique_ptr<Lease>> Lease::AcquireWhenFree(const LeaseOptions& options,
                                                              std::function<void()> on_lost,
                                                              const LeaseWaitOptions& wait) {
  if (!(wait.poll_s > 0)) return absl::InvalidArgumentError("lease poll_s must be > 0");
  // One session for the whole wait (a new one per poll would cost the server a backend
  // process each time); replaced only when it breaks.
  Conn conn;
  std::string last_reason;
  while (true) {
    absl::Status why;
    if (conn == nullptr) {
      absl::StatusOr<Conn> c = Connect(options);
      if (c.ok()) {
        conn = *std::move(c);
      } else {
        why = c.status();
      }
    }
    if (conn != nullptr) {
      why = TryLock(conn.get(), options);
      if (why.ok()) return std::unique_ptr<Lease>(new Lease(std::move(conn), options, on_lost));
      if (PQstatus(conn.get()) != CONNECTION_OK) conn.reset();
    }
    if (why.code() != absl::StatusCode::kFailedPrecondition &&
        why.code() != absl::StatusCode::kUnavailable) {
      return why;  // an error that waiting would not cure
    }
    if (wait.on_wait && why.message() != last_reason) wait.on_wait(why);
    last_reason = std::string(why.message());
    const absl::Time until = absl::Now() + absl::Seconds(wait.poll_s);
    do {
      if (wait.cancel != nullptr && wait.cancel->cancelled()) {
        return absl::CancelledError(absl::StrCat("stopped waiting; ", last_reason));
      }
      absl::SleepFor(std::min(absl::Milliseconds(50), until - absl::Now()));
    } while (absl::Now() < until);
  }
}

}  // namespace avatar::pg

// An exclusive PostgreSQL advisory lock held by a session of its own: the coordinator takes
// one per job-store schema so that two coordinators never run the same jobs. The lock lives
// as long as the session: when its holder exits or its connection breaks, PostgreSQL
// releases it and another process can take it. A watchdog pings the session; when a ping
// fails the holder must assume another process may take over, and `on_lost` runs once.
#ifndef AVATAR_COMMON_POSTGRES_PG_LEASE_H_
#define AVATAR_COMMON_POSTGRES_PG_LEASE_H_

#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/synchronization/notification.h"
#include "common/postgres/pg_pool.h"
#include "common/util/cancel.h"

namespace avatar::pg {

struct LeaseOptions {
  std::string conninfo;  // as PoolOptions::conninfo
  std::string name;      // what is leased, e.g. "avatar coordinator: schema avatar"
  // Shown to a process that finds the lease taken (as the session's application_name).
  std::string holder = "avatard";
  double check_interval_s = 1;
  int connect_timeout_s = 10;
};

// How Lease::AcquireWhenFree waits (a standby).
struct LeaseWaitOptions {
  // Seconds between tries while the lease is held or the server cannot be reached (> 0).
  double poll_s = 1;
  // Stops the wait with CANCELLED (checked every 50 ms); null: wait until acquired.
  const CancelToken* cancel = nullptr;
  // Told why it waits (the holder, or why the server cannot be reached) each time that reason
  // changes; optional.
  std::function<void(const absl::Status&)> on_wait;
};

class Lease {
 public:
  // FAILED_PRECONDITION naming the current holder (its application_name, address and since
  // when) if another session holds it; UNAVAILABLE if the server cannot be reached.
  static absl::StatusOr<std::unique_ptr<Lease>> Acquire(const LeaseOptions& options,
                                                        std::function<void()> on_lost);
  // As Acquire, but while another session holds the lease or the server cannot be reached,
  // tries again every wait.poll_s until it gets it, on one session for the whole wait
  // (reconnecting only when it breaks); CANCELLED when wait.cancel fires,
  // INVALID_ARGUMENT for a bad poll_s. Other errors (e.g. a refused login) are returned at
  // once, since waiting would not cure them.
  static absl::StatusOr<std::unique_ptr<Lease>> AcquireWhenFree(const LeaseOptions& options,
                                                                std::function<void()> on_lost,
                                                                const LeaseWaitOptions& wait);
  // Stops the watchdog and ends the session, releasing the lock.
  ~Lease();

 private:
  Lease(Conn conn, LeaseOptions options, std::function<void()> on_lost);
  void Watch();

  Conn conn_;
  const LeaseOptions options_;
  const std::function<void()> on_lost_;
  absl::Notification stop_;
  std::thread watchdog_;
};

}  // namespace avatar::pg

#endif  // AVATAR_COMMON_POSTGRES_PG_LEASE_H_

// Test-only: a real PostgreSQL server of its own for a test binary, on 127.0.0.1 and a free
// port, in a fresh data directory (initdb, trust authentication, fsync off), stopped and
// removed when the object is destroyed. Run as root it runs the server as the `postgres`
// user (PostgreSQL refuses root). The binaries come from $AVATAR_PG_BINDIR or Debian's
// /usr/lib/postgresql/<version>/bin (the `postgresql` package that scripts/setup installs).
#ifndef AVATAR_COMMON_POSTGRES_POSTGRES_TEST_SERVER_H_
#define AVATAR_COMMON_POSTGRES_POSTGRES_TEST_SERVER_H_

#include <sys/types.h>

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace avatar {

class PostgresTestServer {
 public:
  // initdb + start; waits until the server accepts connections (up to 60 s).
  static absl::StatusOr<std::unique_ptr<PostgresTestServer>> Start();
  ~PostgresTestServer();

  // libpq connection string for the server's "postgres" database as its superuser.
  std::string conninfo() const;
  int port() const { return port_; }

  // Fast shutdown (connections are cut) and a restart on the same port and data: for tests
  // of what clients see while the server is away.
  absl::Status Stop();
  absl::Status Restart();

 private:
  PostgresTestServer() = default;
  absl::Status Launch();

  std::string bindir_;
  std::string root_;      // removed on destruction
  std::string data_dir_;  // root_/data, owned by the server's user
  std::string run_as_;    // empty: this user
  int port_ = 0;
  pid_t pid_ = -1;
};

}  // namespace avatar

#endif  // AVATAR_COMMON_POSTGRES_POSTGRES_TEST_SERVER_H_

# libpq plumbing shared by the PostgreSQL backends (common/jobstore, common/objstore's
# catalog): connection pool, prepared statements, versioned schema, status mapping; and a real
# PostgreSQL server for tests and benchmarks.
avatar_library(avatar_postgres
  SRCS pg_pool.cc pg_lease.cc
  DEPS avatar_util PostgreSQL::PostgreSQL absl::status absl::statusor absl::strings
       absl::synchronization absl::time)

avatar_library(avatar_postgres_test_server
  SRCS postgres_test_server.cc
  DEPS avatar_util PostgreSQL::PostgreSQL absl::status absl::statusor absl::strings)

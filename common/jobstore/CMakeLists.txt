# Durable job/video/upload/avatar records: the JobStore interface, SQLite (WAL), PostgreSQL
# and memory backends, and the conformance suite every backend's test runs.
avatar_library(avatar_jobstore
  SRCS job_store_util.cc memory_job_store.cc sqlite_util.cc sqlite_job_store.cc
       postgres_job_store.cc
  DEPS avatar_util avatar_postgres SQLite::SQLite3 absl::status absl::statusor
       absl::strings absl::str_format absl::synchronization absl::time)

if(AVATAR_BUILD_TESTS)
  # Test-only library: backends (memory, SQLite, PostgreSQL) register it from tests.
  avatar_library(avatar_jobstore_conformance
    SRCS job_store_conformance.cc
    DEPS avatar_jobstore GTest::gtest Threads::Threads)
  avatar_test(postgres_job_store_test
    SRCS postgres_job_store_test.cc
    DEPS avatar_jobstore avatar_jobstore_conformance avatar_postgres_test_server
    TIMEOUT 180)
  avatar_test(jobstore_test
    SRCS jobstore_test.cc sqlite_job_store_test.cc
    DEPS avatar_jobstore avatar_jobstore_conformance SQLite::SQLite3
    TIMEOUT 120)
endif()

avatar_benchmark(jobstore_bench SRCS jobstore_bench.cc
  DEPS avatar_jobstore avatar_postgres_test_server)

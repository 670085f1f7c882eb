# Object storage: the ObjectStore interface, memory, filesystem and S3 (+ PostgreSQL catalog)
# backends, and the conformance suite every backend's test runs.
avatar_library(avatar_objstore
  SRCS object_store.cc memory_object_store.cc fs_io.cc fs_object_store.cc
  DEPS avatar_util absl::status absl::statusor absl::strings absl::str_format
       absl::synchronization absl::time absl::flat_hash_map)

# S3-compatible bucket for the bytes + PostgreSQL catalog: the store past one machine.
avatar_library(avatar_s3_object_store
  SRCS s3_object_store.cc
  DEPS avatar_objstore avatar_s3 avatar_postgres avatar_util absl::status absl::statusor
       absl::strings absl::str_format absl::synchronization absl::time)

if(AVATAR_BUILD_TESTS)
  # Test-only library: backends (memory, fs, S3) register it from their tests.
  avatar_library(avatar_objstore_conformance
    SRCS object_store_conformance.cc object_store_conformance_list.cc
         object_store_conformance_concurrency.cc
    DEPS avatar_objstore GTest::gtest Threads::Threads)
  avatar_test(objstore_test
    SRCS objstore_test.cc fs_object_store_test.cc
    DEPS avatar_objstore avatar_objstore_conformance
    TIMEOUT 120)
  avatar_test(s3_object_store_test
    SRCS s3_object_store_test.cc
    DEPS avatar_s3_object_store avatar_objstore_conformance avatar_s3_test_server
         avatar_postgres_test_server
    TIMEOUT 300)
endif()

avatar_benchmark(objstore_bench SRCS objstore_bench.cc
  DEPS avatar_objstore avatar_s3_object_store avatar_s3_test_server avatar_postgres_test_server)

# S3 REST client (libcurl + SigV4) for the S3-backed object store, and a real S3-compatible
# server (s3rver) for tests.
avatar_library(avatar_s3
  SRCS s3_client.cc
  DEPS avatar_util CURL::libcurl OpenSSL::Crypto absl::random_random absl::status
       absl::statusor absl::strings absl::synchronization absl::time)

avatar_library(avatar_s3_test_server
  SRCS s3_test_server.cc
  DEPS avatar_s3 avatar_util absl::status absl::statusor absl::strings)

avatar_test(s3_client_test SRCS s3_client_test.cc DEPS avatar_s3 avatar_s3_test_server
  TIMEOUT 120)

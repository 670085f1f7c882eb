# C++ SDK for the public AvatarService (gRPC). Its tests run against the real in-process
# server (services/avatard).
avatar_library(avatar_client
  SRCS avatar_client.cc transfer.cc
  DEPS avatar_proto avatar_rpc avatar_util gRPC::grpc++ absl::status absl::statusor
       absl::strings)

avatar_test(avatar_client_test SRCS avatar_client_test.cc
  DEPS avatar_client avatar_server absl::strings TIMEOUT 300)

# gRPC edge helpers: status conversion, bearer-token auth, server credentials/health.
avatar_library(avatar_rpc
  SRCS grpc_status.cc auth.cc server_util.cc
  DEPS avatar_util gRPC::grpc++ gRPC::grpc++_reflection absl::status absl::strings)

avatar_test(rpc_test SRCS rpc_test.cc DEPS avatar_rpc)

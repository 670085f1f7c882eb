# Stage interface and registry (no RPC), plus the gRPC worker-service adapter.
avatar_library(avatar_stage SRCS stage.cc DEPS avatar_proto avatar_objstore avatar_util)
avatar_library(avatar_stage_grpc SRCS worker_service.cc DEPS avatar_stage avatar_rpc gRPC::grpc++)

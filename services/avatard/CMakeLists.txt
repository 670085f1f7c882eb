# avatard: server assembly (library, used in-process by avatarctl and tests) and binary.
avatar_library(avatar_server
  SRCS server.cc
  DEPS avatar_coordinator avatar_ingestion avatar_training avatar_appearance avatar_motion
       avatar_stage_grpc avatar_storage_service avatar_rpc avatar_objstore avatar_s3_object_store avatar_jobstore avatar_postgres gRPC::grpc++
       gRPC::grpc++_reflection)

add_executable(avatard main.cc)
target_link_libraries(avatard PRIVATE avatar_server avatar_util avatar_torch_util absl::flags absl::flags_parse absl::flags_usage)

# Stage interface and registry (no RPC), object-store helpers and the analysed-frame set
# stages share, plus the gRPC worker-service adapter.
avatar_library(avatar_stage SRCS stage.cc stage_io.cc analysed_frames.cc
  DEPS avatar_proto avatar_objstore avatar_util Eigen3::Eigen ${OpenCV_LIBS} nlohmann_json::nlohmann_json)
avatar_library(avatar_stage_grpc SRCS worker_service.cc DEPS avatar_stage avatar_rpc gRPC::grpc++)

# Internal StorageService: the coordinator's object store over gRPC for remote workers.
avatar_library(avatar_storage_service SRCS storage_service.cc
  DEPS avatar_proto avatar_objstore avatar_rpc gRPC::grpc++)

if(AVATAR_BUILD_TESTS)
  avatar_test(storage_service_test SRCS storage_service_test.cc
    DEPS avatar_storage_service avatar_objstore_conformance TIMEOUT 300)
endif()

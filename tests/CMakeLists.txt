# Integration tests: a real in-process server on an unused loopback port, driven through the
# SDK (and raw stubs for protocol-level bad input), and the API benchmark.
if(NOT AVATAR_BUILD_TESTS)
  return()
endif()
set(wire_out ${CMAKE_CURRENT_BINARY_DIR}/gen)
add_custom_command(
  OUTPUT ${wire_out}/grpc_wire_test.pb.cc ${wire_out}/grpc_wire_test.pb.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${wire_out}
  COMMAND ${AVATAR_PROTOC} -I ${CMAKE_CURRENT_SOURCE_DIR}/proto --cpp_out=${wire_out}
          ${CMAKE_CURRENT_SOURCE_DIR}/proto/grpc_wire_test.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/proto/grpc_wire_test.proto)
add_library(avatar_wire_test_proto STATIC ${wire_out}/grpc_wire_test.pb.cc)
target_include_directories(avatar_wire_test_proto PUBLIC ${wire_out})
target_link_libraries(avatar_wire_test_proto PUBLIC protobuf::libprotobuf)

avatar_library(avatar_test_server SRCS integration/test_server.cc
  DEPS avatar_server avatar_client avatar_objstore avatar_util GTest::gtest)
target_compile_definitions(avatar_test_server PRIVATE AVATAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

avatar_test(platform_test SRCS integration/platform_test.cc
  DEPS avatar_test_server avatar_wire_test_proto avatar_gltf avatar_gltf_validator TIMEOUT 600)
avatar_test(bad_input_test SRCS integration/bad_input_test.cc
  DEPS avatar_test_server TIMEOUT 300)
avatar_test(access_test SRCS integration/access_test.cc
  DEPS avatar_test_server TIMEOUT 300)

avatar_benchmark(api_bench SRCS integration/api_bench.cc DEPS avatar_test_server)
avatar_test(distributed_test SRCS integration/distributed_test.cc
  DEPS avatar_test_server avatar_postgres_test_server avatar_s3_test_server
       avatar_s3_object_store PostgreSQL::PostgreSQL TIMEOUT 300)
avatar_test(avatard_binary_test SRCS integration/avatard_binary_test.cc
  DEPS avatar_test_server TIMEOUT 300)
add_dependencies(avatard_binary_test avatard)
target_compile_definitions(avatard_binary_test PRIVATE AVATARD_PATH="$<TARGET_FILE:avatard>")

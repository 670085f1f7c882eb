# Generated C++ for proto/avatar/v1/*.proto, as one library: avatar_proto.
file(GLOB AVATAR_PROTOS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/avatar/v1/*.proto)
set(gen_srcs)
foreach(p ${AVATAR_PROTOS})
  get_filename_component(base ${p} NAME_WE)
  set(out ${PROJECT_BINARY_DIR}/avatar/v1)
  list(APPEND gen_srcs ${out}/${base}.pb.cc ${out}/${base}.grpc.pb.cc)
  add_custom_command(
    OUTPUT ${out}/${base}.pb.cc ${out}/${base}.pb.h ${out}/${base}.grpc.pb.cc ${out}/${base}.grpc.pb.h
    COMMAND ${CMAKE_COMMAND} -E make_directory ${out}
    COMMAND ${AVATAR_PROTOC} -I ${CMAKE_CURRENT_SOURCE_DIR} --cpp_out=${PROJECT_BINARY_DIR}
            --grpc_out=${PROJECT_BINARY_DIR} --plugin=protoc-gen-grpc=${AVATAR_GRPC_CPP_PLUGIN} ${p}
    DEPENDS ${p} ${AVATAR_PROTOS}
    COMMENT "protoc ${base}.proto")
endforeach()
if(gen_srcs)
  avatar_library(avatar_proto SRCS ${gen_srcs} DEPS protobuf::libprotobuf gRPC::grpc++)
endif()

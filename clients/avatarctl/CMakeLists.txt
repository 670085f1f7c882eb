# avatarctl: the command-line client, built as two binaries (embedded.h).
#   avatarctl-embedded: without --server it runs the embedded server in-process; the local
#     commands (analyze, render, export-template) call the libraries.
#   avatarctl: the same commands with gRPC and the SDK only; it execs avatarctl-embedded
#     (from its own folder) for the command lines that need the server in-process or a
#     local command, so remote commands do not load libtorch.
avatar_library(avatarctl_cli
  SRCS cli_args.cc commands.cc progress.cc session.cc local_command_table.cc
  DEPS avatar_client avatar_util absl::strings absl::str_format absl::time
       protobuf::libprotobuf nlohmann_json::nlohmann_json)

add_executable(avatarctl-embedded main.cc embedded.cc local_commands.cc)
target_include_directories(avatarctl-embedded PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
target_link_libraries(avatarctl-embedded PRIVATE avatarctl_cli avatar_server avatar_face
                      avatar_render avatar_rig avatar_head avatar_gltf avatar_util
                      avatar_torch_util absl::strings)

add_executable(avatarctl main.cc handoff.cc)
target_include_directories(avatarctl PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
target_link_libraries(avatarctl PRIVATE avatarctl_cli absl::strings)
# Building avatarctl builds what it hands off to.
add_dependencies(avatarctl avatarctl-embedded)

# CLI tests run the built binaries as subprocesses against the embedded server and a
# remote server started by the test.
avatar_test(avatarctl_test SRCS avatarctl_test.cc
  DEPS avatar_server avatar_util absl::strings nlohmann_json::nlohmann_json TIMEOUT 300)
if(TARGET avatarctl_test)
  add_dependencies(avatarctl_test avatarctl avatarctl-embedded)
  target_compile_definitions(avatarctl_test PRIVATE
    AVATARCTL_PATH="$<TARGET_FILE:avatarctl>"
    AVATARCTL_EMBEDDED_PATH="$<TARGET_FILE:avatarctl-embedded>")
endif()

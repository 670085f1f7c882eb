# avatarctl: the command-line client. Without --server it runs the embedded server
# in-process; the local commands (analyze, render, export-template) call the libraries.
add_executable(avatarctl
  main.cc cli_args.cc commands.cc progress.cc session.cc local_commands.cc)
target_include_directories(avatarctl PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
target_link_libraries(avatarctl PRIVATE avatar_client avatar_server avatar_face avatar_render
                      avatar_rig avatar_head avatar_gltf avatar_util avatar_torch_util absl::strings
                      absl::str_format absl::time protobuf::libprotobuf nlohmann_json::nlohmann_json)

# CLI tests run the built binary as a subprocess against its embedded server.
avatar_test(avatarctl_test SRCS avatarctl_test.cc
  DEPS avatar_util absl::strings nlohmann_json::nlohmann_json TIMEOUT 300)
if(TARGET avatarctl_test)
  add_dependencies(avatarctl_test avatarctl)
  target_compile_definitions(avatarctl_test PRIVATE AVATARCTL_PATH="$<TARGET_FILE:avatarctl>")
endif()

# glTF (GLB) export and import of the rigged avatar: tinygltf + OpenImageIO PNG textures.
avatar_library(avatar_gltf
  SRCS gltf_builder.cc gltf_export.cc gltf_load.cc
  DEPS avatar_rig avatar_head avatar_util TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json
       OpenImageIO::OpenImageIO Eigen3::Eigen absl::status absl::statusor absl::strings)

# The glTF tests run the Khronos validator (pinned by scripts/fetch_assets) through node.
set(AVATAR_GLTF_NODE "${AVATAR_NODE}")
if(NOT AVATAR_GLTF_NODE)
  set(AVATAR_GLTF_NODE "node")
endif()
avatar_test(gltf_test SRCS gltf_test.cc DEPS avatar_gltf TIMEOUT 180)
if(TARGET gltf_test)
  target_compile_definitions(gltf_test PRIVATE
    AVATAR_GLTF_NODE="${AVATAR_GLTF_NODE}"
    AVATAR_GLTF_VALIDATOR_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/validate_gltf.js")
endif()

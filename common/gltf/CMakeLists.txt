# glTF (GLB) export and import of the rigged avatar: tinygltf + OpenImageIO PNG textures.
avatar_library(avatar_gltf
  SRCS gltf_builder.cc gltf_export.cc gltf_load.cc
  DEPS avatar_rig avatar_head avatar_util TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json
       OpenImageIO::OpenImageIO Eigen3::Eigen absl::status absl::statusor absl::strings)

# The validator runner (tests and evaluation tools) calls the Khronos validator pinned by
# scripts/fetch_assets through node.
set(AVATAR_GLTF_NODE "${AVATAR_NODE}")
if(NOT AVATAR_GLTF_NODE)
  set(AVATAR_GLTF_NODE "node")
endif()
avatar_library(avatar_gltf_validator SRCS gltf_validator.cc
  DEPS nlohmann_json::nlohmann_json absl::status absl::statusor absl::strings)
target_compile_definitions(avatar_gltf_validator PRIVATE
  AVATAR_GLTF_NODE="${AVATAR_GLTF_NODE}"
  AVATAR_GLTF_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  AVATAR_GLTF_VALIDATOR_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/validate_gltf.js")
avatar_test(gltf_test SRCS gltf_test.cc DEPS avatar_gltf avatar_gltf_validator TIMEOUT 180)

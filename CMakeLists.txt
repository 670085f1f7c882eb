# Avatar capture backend: gRPC services that turn ordinary video of one person into a rigged,
# textured glTF head avatar and per-frame facial motion capture. See README.md.
cmake_minimum_required(VERSION 3.22)
project(avatar_backend LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
# -g costs link time and disk on 2 cores; keep symbols light.
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")

option(AVATAR_BUILD_TESTS "Build tests" ON)
option(AVATAR_BUILD_BENCHMARKS "Build benchmarks" ON)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(AvatarHelpers)
include(AvatarDependencies)

if(AVATAR_BUILD_TESTS)
  enable_testing()
endif()

# Folders to leave out of the build (development only), e.g. -DAVATAR_SKIP_DIRS=common/deepfake
set(AVATAR_SKIP_DIRS "" CACHE STRING "Library folders to leave out (development only)")

# Every folder below is one library (one CMake target) with its tests beside it.
add_subdirectory(proto)
foreach(dir
    common/util
    common/postgres
    common/s3
    common/objstore
    common/jobstore
    common/media
    common/rpc
    common/face
    common/curation
    common/head
    common/rig
    common/render
    common/gltf
    common/deepfake
    common/fit
    common/texture
    common/diffrender
    common/motion
    common/regress
    services/stage
    services/storage
    services/ingestion
    services/training
    services/appearance
    services/motion
    services/coordinator
    services/avatard
    clients/cpp
    clients/avatarctl
    tests)
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt" AND NOT dir IN_LIST AVATAR_SKIP_DIRS)
    add_subdirectory(${dir})
  endif()
endforeach()

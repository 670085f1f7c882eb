# All third-party packages, found once (Debian 12 packages listed in scripts/packages.txt).
# Imported targets used by the libraries:
#   absl::*            Abseil 20220623
#   protobuf::libprotobuf, gRPC::grpc++, gRPC::grpc++_reflection
#   OpenCV: ${OpenCV_LIBS} (core imgproc imgcodecs videoio calib3d)
#   Eigen3::Eigen, SQLite::SQLite3, PostgreSQL::PostgreSQL (libpq), CURL::libcurl,
#   OpenSSL::Crypto,
#   Threads::Threads
#   OpenImageIO::OpenImageIO, dlib::dlib, TinyGLTF::TinyGLTF, nlohmann_json::nlohmann_json
#   avatar_torch (interface target wrapping ${TORCH_LIBRARIES})
#   GTest::gtest GTest::gmock benchmark::benchmark
find_package(Threads REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(PostgreSQL REQUIRED)
find_package(CURL REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d)
find_package(OpenImageIO CONFIG REQUIRED)
find_package(dlib CONFIG REQUIRED)
find_package(TinyGLTF CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark CONFIG REQUIRED)

# libtorch (CPU): Debian's TorchConfig. Wrapped so only the few targets that need it pay
# for its include paths and link flags.
find_package(Torch CONFIG REQUIRED)
add_library(avatar_torch INTERFACE)
target_link_libraries(avatar_torch INTERFACE ${TORCH_LIBRARIES})
target_include_directories(avatar_torch INTERFACE ${TORCH_INCLUDE_DIRS})

find_program(AVATAR_PROTOC protoc REQUIRED)
find_program(AVATAR_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
find_program(AVATAR_NODE node)

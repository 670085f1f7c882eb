avatar_library(avatar_util
  SRCS status_macros.cc sha256.cc ids.cc
  DEPS absl::status absl::statusor absl::strings absl::str_format absl::synchronization
       OpenSSL::Crypto)

avatar_test(util_test SRCS util_test.cc DEPS avatar_util)

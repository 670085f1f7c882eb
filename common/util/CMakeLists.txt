avatar_library(avatar_util
  SRCS status_macros.cc sha256.cc ids.cc allocator.cc subprocess.cc
  DEPS absl::status absl::statusor absl::strings absl::str_format absl::synchronization
       OpenSSL::Crypto)

avatar_test(util_test SRCS util_test.cc DEPS avatar_util)

# libtorch glue for common/deepfake and common/regress (the only users of torch).
avatar_library(avatar_torch_util SRCS torch_util.cc torch_cpu_cache.cc
  DEPS avatar_torch absl::cleanup absl::status absl::strings absl::synchronization
       absl::flat_hash_map absl::bits)

avatar_test(torch_cpu_cache_test SRCS torch_cpu_cache_test.cc DEPS avatar_torch_util absl::statusor)

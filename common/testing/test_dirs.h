// Test-only helper shared by the library tests: fresh temporary directories below one
// per-process base that is removed when the test binary finishes.
#ifndef AVATAR_COMMON_TESTING_TEST_DIRS_H_
#define AVATAR_COMMON_TESTING_TEST_DIRS_H_

#include <stdlib.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "gtest/gtest.h"

namespace avatar {

inline const std::string& TestBaseDir() {
  static const std::string* base = [] {
    std::string pattern = ::testing::TempDir() + "avatar_test_XXXXXX";
    if (::mkdtemp(pattern.data()) == nullptr) std::abort();
    struct Cleanup : ::testing::Environment {
      explicit Cleanup(std::string d) : dir(std::move(d)) {}
      void TearDown() override {
        std::error_code ignored;
        std::filesystem::remove_all(dir, ignored);
      }
      std::string dir;
    };
    ::testing::AddGlobalTestEnvironment(new Cleanup(pattern));
    return new std::string(pattern);
  }();
  return *base;
}

// A new, empty directory; `tag` makes it recognisable when debugging a failure.
inline std::string NewTestDir(const std::string& tag) {
  std::string pattern = TestBaseDir() + "/" + tag + "_XXXXXX";
  if (::mkdtemp(pattern.data()) == nullptr) std::abort();
  return pattern;
}

}  // namespace avatar

#endif  // AVATAR_COMMON_TESTING_TEST_DIRS_H_

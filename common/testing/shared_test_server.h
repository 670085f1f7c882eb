// Test-only: one helper server (PostgreSQL, s3rver) per test binary, started on first use
// and destroyed after the last test. A server that cannot start fails the test that asked
// for it, naming what was being started.
#ifndef AVATAR_COMMON_TESTING_SHARED_TEST_SERVER_H_
#define AVATAR_COMMON_TESTING_SHARED_TEST_SERVER_H_

#include <memory>

#include "absl/status/statusor.h"
#include "gtest/gtest.h"

namespace avatar {

// `start` returns absl::StatusOr<std::unique_ptr<T>>; each call site (its own lambda type)
// gets its own server. Returns null when it could not start.
template <typename T, typename Start>
T* SharedTestServer(const char* what, Start start) {
  static T* server = [&]() -> T* {
    absl::StatusOr<std::unique_ptr<T>> started = start();
    if (!started.ok()) {
      ADD_FAILURE() << "cannot start " << what << ": " << started.status();
      return nullptr;
    }
    struct Stop : ::testing::Environment {
      explicit Stop(T* s) : s(s) {}
      void TearDown() override { delete s; }
      T* s;
    };
    T* raw = started->release();
    ::testing::AddGlobalTestEnvironment(new Stop(raw));
    return raw;
  }();
  return server;
}

}  // namespace avatar

#endif  // AVATAR_COMMON_TESTING_SHARED_TEST_SERVER_H_

// Shared pieces of the ObjectStore conformance suite's .cc files: the test-case table and
// status assertion macros. Not for use outside common/objstore.
#ifndef AVATAR_COMMON_OBJSTORE_OBJECT_STORE_CONFORMANCE_INTERNAL_H_
#define AVATAR_COMMON_OBJSTORE_OBJECT_STORE_CONFORMANCE_INTERNAL_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/objstore/object_store_conformance.h"
#include "gtest/gtest.h"

namespace avatar {
namespace objstore_conformance {

struct Case {
  const char* name;
  void (*body)(ObjectStore& store, const ObjectStoreConformanceOptions& options);
};

std::vector<Case> BasicCases();        // object_store_conformance.cc
std::vector<Case> ListDeleteCases();   // object_store_conformance_list.cc
std::vector<Case> ConcurrencyCases();  // object_store_conformance_concurrency.cc

inline absl::Status StatusOf(const absl::Status& status) { return status; }
template <typename T>
absl::Status StatusOf(const absl::StatusOr<T>& status_or) {
  return status_or.status();
}

// Deterministic, position-dependent bytes (seeded) so misplaced or mixed chunks are caught.
std::string PatternBytes(size_t size, uint32_t seed);

}  // namespace objstore_conformance
}  // namespace avatar

#define OBJSTORE_CONCAT_INNER_(a, b) a##b
#define OBJSTORE_CONCAT_(a, b) OBJSTORE_CONCAT_INNER_(a, b)

#define OS_ASSERT_OK(expr)                                                       \
  do {                                                                           \
    const ::absl::Status os_status_ = ::avatar::objstore_conformance::StatusOf(expr); \
    ASSERT_TRUE(os_status_.ok()) << #expr << ": " << os_status_;                 \
  } while (0)

#define OS_EXPECT_OK(expr)                                                       \
  do {                                                                           \
    const ::absl::Status os_status_ = ::avatar::objstore_conformance::StatusOf(expr); \
    EXPECT_TRUE(os_status_.ok()) << #expr << ": " << os_status_;                 \
  } while (0)

// Asserts the code and that the message contains `substr`.
#define OS_EXPECT_ERROR(expr, want_code, want_substr)                              \
  do {                                                                             \
    const ::absl::Status os_status_ = ::avatar::objstore_conformance::StatusOf(expr); \
    EXPECT_EQ(os_status_.code(), want_code) << #expr << ": " << os_status_;        \
    EXPECT_NE(std::string(os_status_.message()).find(want_substr), std::string::npos) \
        << #expr << ": message \"" << os_status_.message() << "\" lacks \""          \
        << want_substr << "\"";                                                   \
  } while (0)

#define OS_ASSIGN_OR_FAIL(lhs, expr) \
  OS_ASSIGN_OR_FAIL_IMPL_(OBJSTORE_CONCAT_(os_statusor_, __LINE__), lhs, expr)
#define OS_ASSIGN_OR_FAIL_IMPL_(so, lhs, expr)                  \
  auto so = (expr);                                             \
  ASSERT_TRUE(so.ok()) << #expr << ": " << so.status();         \
  lhs = std::move(so).value()

#endif  // AVATAR_COMMON_OBJSTORE_OBJECT_STORE_CONFORMANCE_INTERNAL_H_

// Reusable GoogleTest conformance suite for JobStore backends (memory, SQLite,
// PostgreSQL). A backend's test registers it once from a static initializer:
//   static const bool kRegistered = [] {
//     RegisterJobStoreConformanceTests("MemoryJobStore", {[] { return NewMemoryJobStore(); }});
//     return true;
//   }();
#ifndef AVATAR_COMMON_JOBSTORE_JOB_STORE_CONFORMANCE_H_
#define AVATAR_COMMON_JOBSTORE_JOB_STORE_CONFORMANCE_H_

#include <functional>
#include <memory>
#include <string>

#include "common/jobstore/job_store.h"

namespace avatar {

struct JobStoreConformanceOptions {
  // Returns a fresh, empty store; called once per test.
  std::function<std::unique_ptr<JobStore>()> factory;
};

// Adds the suite's tests under the GoogleTest suite `suite_name` ("<suite_name>.CreateAndGet",
// ...). Call before RUN_ALL_TESTS.
void RegisterJobStoreConformanceTests(const std::string& suite_name,
                                      JobStoreConformanceOptions options);

}  // namespace avatar

#endif  // AVATAR_COMMON_JOBSTORE_JOB_STORE_CONFORMANCE_H_

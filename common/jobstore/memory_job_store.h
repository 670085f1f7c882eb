// In-memory JobStore with the same semantics as the SQLite backend (same validation, page
// tokens, CAS and ordering), for tests of the coordinator and services. Thread-safe.
#ifndef AVATAR_COMMON_JOBSTORE_MEMORY_JOB_STORE_H_
#define AVATAR_COMMON_JOBSTORE_MEMORY_JOB_STORE_H_

#include <memory>

#include "common/jobstore/job_store.h"

namespace avatar {

std::unique_ptr<JobStore> NewMemoryJobStore();

}  // namespace avatar

#endif  // AVATAR_COMMON_JOBSTORE_MEMORY_JOB_STORE_H_

// Runs the JobStore conformance suite against the memory and SQLite backends.
#include <stdlib.h>

#include <filesystem>
#include <memory>
#include <string>

#include "common/jobstore/job_store_conformance.h"
#include "common/jobstore/memory_job_store.h"
#include "common/jobstore/sqlite_job_store.h"
#include "common/testing/test_dirs.h"
#include "gtest/gtest.h"

namespace avatar {
namespace {

std::unique_ptr<JobStore> NewTestSqliteStore() {
  SqliteJobStoreOptions options;
  options.path = NewTestDir("conformance") + "/jobs.db";
  absl::StatusOr<std::unique_ptr<JobStore>> store = OpenSqliteJobStore(options);
  EXPECT_TRUE(store.ok()) << store.status();
  return store.ok() ? std::move(store).value() : nullptr;
}

const bool kRegistered = [] {
  RegisterJobStoreConformanceTests("MemoryJobStore", {[] { return NewMemoryJobStore(); }});
  RegisterJobStoreConformanceTests("SqliteJobStore", {NewTestSqliteStore});
  return true;
}();

}  // namespace
}  // namespace avatar

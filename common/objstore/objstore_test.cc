// Runs the ObjectStore conformance suite against the memory and filesystem backends.
#include <memory>

#include "common/objstore/fs_object_store.h"
#include "common/objstore/memory_object_store.h"
#include "common/objstore/object_store_conformance.h"
#include "common/testing/test_dirs.h"
#include "gtest/gtest.h"

namespace avatar {
namespace {

std::unique_ptr<ObjectStore> NewTestFsStore() {
  FsObjectStoreOptions options;
  options.root = NewTestDir("conformance");
  absl::StatusOr<std::unique_ptr<ObjectStore>> store = NewFsObjectStore(options);
  EXPECT_TRUE(store.ok()) << store.status();
  return store.ok() ? std::move(store).value() : nullptr;
}

const bool kRegistered = [] {
  RegisterObjectStoreConformanceTests("MemoryObjectStore",
                                      {[] { return NewMemoryObjectStore(); },
                                       /*key_can_be_directory=*/true});
  RegisterObjectStoreConformanceTests("FsObjectStore",
                                      {NewTestFsStore, /*key_can_be_directory=*/false});
  return true;
}();

}  // namespace
}  // namespace avatar

// Reusable GoogleTest conformance suite for ObjectStore backends (after TensorStore's
// kvstore/test_util): every backend's test registers it once, e.g.
//   static const bool kRegistered = [] {
//     RegisterObjectStoreConformanceTests("MemoryObjectStore", {[] { return NewMemoryObjectStore(); }});
//     return true;
//   }();
// which adds tests named "MemoryObjectStore.PutGetSmall", "MemoryObjectStore.ListPaging", ...
#ifndef AVATAR_COMMON_OBJSTORE_OBJECT_STORE_CONFORMANCE_H_
#define AVATAR_COMMON_OBJSTORE_OBJECT_STORE_CONFORMANCE_H_

#include <functional>
#include <memory>
#include <string>

#include "common/objstore/object_store.h"

namespace avatar {

struct ObjectStoreConformanceOptions {
  // Returns a fresh, empty store; called once per test (the store is destroyed after it).
  std::function<std::unique_ptr<ObjectStore>()> factory;
  // Whether a key may coexist with keys below it ("a" and "a/b"). Object stores with flat
  // namespaces (memory, S3) can; the plain-file backend cannot and must refuse the second
  // write with FAILED_PRECONDITION while keeping the first object intact.
  bool key_can_be_directory = true;
};

// Registers the suite's tests under the GoogleTest suite `suite_name`. Call before
// RUN_ALL_TESTS (a static initializer in the backend's test file is the usual place).
void RegisterObjectStoreConformanceTests(const std::string& suite_name,
                                         ObjectStoreConformanceOptions options);

}  // namespace avatar

#endif  // AVATAR_COMMON_OBJSTORE_OBJECT_STORE_CONFORMANCE_H_

// In-memory ObjectStore: the reference backend for tests of other components. Thread-safe;
// contents die with the store. Passes the same conformance suite as the durable backends.
#ifndef AVATAR_COMMON_OBJSTORE_MEMORY_OBJECT_STORE_H_
#define AVATAR_COMMON_OBJSTORE_MEMORY_OBJECT_STORE_H_

#include <memory>

#include "common/objstore/object_store.h"

namespace avatar {

// Writers and readers keep the store's contents alive, so they may outlive the store.
std::unique_ptr<ObjectStore> NewMemoryObjectStore();

}  // namespace avatar

#endif  // AVATAR_COMMON_OBJSTORE_MEMORY_OBJECT_STORE_H_

// The remote ObjectStore passes the same conformance suite as the local backends, through a
// real StorageService server on a loopback port (backed by the memory store).
#include <gtest/gtest.h>

#include "common/objstore/memory_object_store.h"
#include "common/objstore/object_store_conformance.h"
#include "services/storage/storage_service.h"

namespace avatar {
namespace {

// One server per test store: each factory call gets a fresh backing store.
struct RemoteFixture {
  std::unique_ptr<ObjectStore> backing = NewMemoryObjectStore();
  StorageServiceImpl service{backing.get(), "internal-token-0123"};
  std::unique_ptr<grpc::Server> server;
  int port = 0;
  RemoteFixture() {
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    b.RegisterService(&service);
    server = b.BuildAndStart();
  }
  ~RemoteFixture() { server->Shutdown(); }
};

// Owns its fixture so the server lives exactly as long as the store under test.
class OwningRemoteStore : public ObjectStore {
 public:
  OwningRemoteStore()
      : fixture_(std::make_unique<RemoteFixture>()),
        remote_(NewRemoteObjectStore(
            grpc::CreateChannel("127.0.0.1:" + std::to_string(fixture_->port),
                                grpc::InsecureChannelCredentials()),
            "internal-token-0123")) {}
  absl::StatusOr<std::unique_ptr<ObjectWriter>> NewWriter(absl::string_view k,
                                                          const WriteOptions& o) override {
    return remote_->NewWriter(k, o);
  }
  absl::StatusOr<std::unique_ptr<ObjectReader>> NewReader(absl::string_view k,
                                                          ByteRange r) override {
    return remote_->NewReader(k, r);
  }
  absl::StatusOr<ObjectInfo> Stat(absl::string_view k) override { return remote_->Stat(k); }
  absl::StatusOr<ListResult> List(absl::string_view p, int n, absl::string_view t) override {
    return remote_->List(p, n, t);
  }
  absl::Status Delete(absl::string_view k, const WriteOptions& o) override {
    return remote_->Delete(k, o);
  }

 private:
  std::unique_ptr<RemoteFixture> fixture_;
  std::unique_ptr<ObjectStore> remote_;
};

const bool kRegistered = [] {
  ObjectStoreConformanceOptions o;
  o.factory = [] { return std::make_unique<OwningRemoteStore>(); };
  RegisterObjectStoreConformanceTests("RemoteObjectStore", o);
  return true;
}();

TEST(StorageServiceTest, RequiresInternalToken) {
  RemoteFixture f;
  auto store = NewRemoteObjectStore(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(f.port), grpc::InsecureChannelCredentials()),
      "wrong-token");
  auto st = store->Stat("a/b");
  EXPECT_EQ(st.status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(st.status().message(), "internal token required");
}

}  // namespace
}  // namespace avatar

// gRPC access to an ObjectStore for workers on other hosts: StorageServiceImpl serves a
// local store; NewRemoteObjectStore is an ObjectStore backed by such a server. Both sides
// pass the object-store conformance suite.
#ifndef AVATAR_SERVICES_STORAGE_STORAGE_SERVICE_H_
#define AVATAR_SERVICES_STORAGE_STORAGE_SERVICE_H_

#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "avatar/v1/storage.grpc.pb.h"
#include "common/objstore/object_store.h"

namespace avatar {

class StorageServiceImpl final : public v1::StorageService::Service {
 public:
  // `token` non-empty: callers must send "authorization: Bearer <token>".
  StorageServiceImpl(ObjectStore* store, std::string token)
      : store_(store), token_(std::move(token)) {}

  grpc::Status Put(grpc::ServerContext* ctx, grpc::ServerReader<v1::PutObjectRequest>* reader,
                   v1::StoredObjectInfo* resp) override;
  grpc::Status Get(grpc::ServerContext* ctx, const v1::GetObjectRequest* req,
                   grpc::ServerWriter<v1::GetObjectResponse>* writer) override;
  grpc::Status Stat(grpc::ServerContext* ctx, const v1::StatObjectRequest* req,
                    v1::StoredObjectInfo* resp) override;
  grpc::Status List(grpc::ServerContext* ctx, const v1::ListObjectsRequest* req,
                    v1::ListObjectsResponse* resp) override;
  grpc::Status Delete(grpc::ServerContext* ctx, const v1::DeleteObjectRequest* req,
                      v1::DeleteObjectResponse* resp) override;

 private:
  ObjectStore* store_;
  std::string token_;
};

// An ObjectStore whose objects live behind a StorageService at `channel`.
std::unique_ptr<ObjectStore> NewRemoteObjectStore(std::shared_ptr<grpc::Channel> channel,
                                                  std::string token);

}  // namespace avatar

#endif  // AVATAR_SERVICES_STORAGE_STORAGE_SERVICE_H_

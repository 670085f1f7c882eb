// Shared gRPC server plumbing: credentials from optional TLS files, health checking and
// reflection for every server.
#ifndef AVATAR_COMMON_RPC_SERVER_UTIL_H_
#define AVATAR_COMMON_RPC_SERVER_UTIL_H_

#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"

namespace avatar {

// Insecure credentials when both paths are empty; TLS from PEM files otherwise.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const std::string& cert_file, const std::string& key_file);

// Turns on grpc.health.v1 and server reflection for servers built afterwards. Call before
// creating any ServerBuilder.
void EnableHealthAndReflection();

}  // namespace avatar

#endif  // AVATAR_COMMON_RPC_SERVER_UTIL_H_

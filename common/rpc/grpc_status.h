// Conversions between absl::Status (library code) and grpc::Status (the RPC edge), done
// once here so codes and messages cross the wire unchanged.
#ifndef AVATAR_COMMON_RPC_GRPC_STATUS_H_
#define AVATAR_COMMON_RPC_GRPC_STATUS_H_

#include <string>

#include <grpcpp/grpcpp.h>

#include "absl/status/status.h"

namespace avatar {

grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

// Canonical upper-case code name, e.g. "INVALID_ARGUMENT".
std::string StatusCodeName(absl::StatusCode code);

}  // namespace avatar

#endif  // AVATAR_COMMON_RPC_GRPC_STATUS_H_

// Helpers shared by the SDK's source files; not part of the public API.
#ifndef AVATAR_CLIENTS_CPP_CLIENT_INTERNAL_H_
#define AVATAR_CLIENTS_CPP_CLIENT_INTERNAL_H_

#include "absl/status/status.h"
#include "clients/cpp/avatar_client.h"
#include "common/rpc/grpc_status.h"

namespace avatar {
namespace client_internal {

// UNAVAILABLE and DEADLINE_EXCEEDED: the connection or server had trouble, the request
// itself was fine, so it can be repeated (streams resume from the server's offset).
bool IsRetryable(const absl::Status& status);

}  // namespace client_internal

template <typename Resp, typename CallFn>
absl::StatusOr<Resp> AvatarClient::Unary(bool retry, CallFn call) const {
  for (int attempt = 0;; ++attempt) {
    auto context = NewContext(options_.rpc_timeout_s);
    Resp response;
    absl::Status status = FromGrpcStatus(call(context.get(), &response));
    if (status.ok()) return response;
    if (!retry || !client_internal::IsRetryable(status) || attempt >= options_.max_retries) {
      return status;
    }
    Backoff(attempt);
  }
}

}  // namespace avatar

#endif  // AVATAR_CLIENTS_CPP_CLIENT_INTERNAL_H_

// Bearer-token authentication: maps `authorization: Bearer <token>` metadata to a tenant.
// Tokens come from a file of "<token> <tenant>" lines; without one, every caller is the
// single tenant "default".
#ifndef AVATAR_COMMON_RPC_AUTH_H_
#define AVATAR_COMMON_RPC_AUTH_H_

#include <map>
#include <string>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"

namespace avatar {

class TokenAuthenticator {
 public:
  // Disabled: everyone is tenant "default".
  TokenAuthenticator() = default;
  // Parses "<token> <tenant>" lines ('#' comments, blank lines ignored). Tenants must match
  // [a-z0-9_-]{1,64} because they become object-key segments.
  static absl::StatusOr<TokenAuthenticator> FromFile(const std::string& path);
  static absl::StatusOr<TokenAuthenticator> FromString(const std::string& text);

  bool enabled() const { return !tenants_.empty(); }
  // UNAUTHENTICATED when the token is missing or unknown.
  absl::StatusOr<std::string> Authenticate(const grpc::ServerContextBase& context) const;

 private:
  std::map<std::string, std::string> tenants_;  // token -> tenant
};

// Cluster-internal RPCs (workers, storage): OK when `token` is empty or the caller sent
// "authorization: Bearer <token>"; UNAUTHENTICATED otherwise.
grpc::Status CheckInternalToken(const grpc::ServerContext& context, const std::string& token);

}  // namespace avatar

#endif  // AVATAR_COMMON_RPC_AUTH_H_

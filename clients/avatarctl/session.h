// Where avatarctl's commands send their RPCs: a remote server (--server) or, by default, an
// all-in-one server started in this process on loopback (like an embedded database), which
// the commands reach through the same SDK.
#ifndef AVATAR_CLIENTS_AVATARCTL_SESSION_H_
#define AVATAR_CLIENTS_AVATARCTL_SESSION_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/cpp/avatar_client.h"

namespace avatar {

class EmbeddedServer;

struct ConnectionOptions {
  // "host:port"; empty starts the embedded server.
  std::string server;
  // Bearer token (--token or $AVATAR_TOKEN); the embedded server ignores it.
  std::string token;
  // Embedded server only: data root (--data_dir, else $AVATAR_DATA_DIR, else
  // ~/.local/share/avatar), created if missing.
  std::string data_dir;
  // Remote only: TLS, with an optional CA bundle.
  bool tls = false;
  std::string tls_ca_file;
  // Passed to ClientOptions::max_retries.
  int max_retries = 8;

  absl::Status Validate() const;
};

class Session {
 public:
  static absl::StatusOr<std::unique_ptr<Session>> Open(const ConnectionOptions& options);
  // Closes the client, then shuts the embedded server down (it checkpoints running jobs,
  // which resume the next time a server opens the same data_dir).
  ~Session();

  AvatarClient& client() { return *client_; }
  bool embedded() const { return server_ != nullptr; }

 private:
  Session() = default;
  std::unique_ptr<EmbeddedServer> server_;
  std::unique_ptr<AvatarClient> client_;
};

}  // namespace avatar

#endif  // AVATAR_CLIENTS_AVATARCTL_SESSION_H_

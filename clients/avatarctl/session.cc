#include "clients/avatarctl/session.h"

#include <filesystem>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "clients/avatarctl/embedded.h"
#include "common/util/status_macros.h"

namespace avatar {

absl::Status ConnectionOptions::Validate() const {
  if (server.empty() && data_dir.empty()) {
    return absl::InvalidArgumentError(
        "no --data_dir for the embedded server (and neither $AVATAR_DATA_DIR nor $HOME is "
        "set)");
  }
  if (!tls && !tls_ca_file.empty()) {
    return absl::InvalidArgumentError("--tls_ca_file needs --tls");
  }
  if (server.empty() && tls) {
    return absl::InvalidArgumentError("--tls needs --server (the embedded server is loopback "
                                      "plaintext)");
  }
  if (max_retries < 0) return absl::InvalidArgumentError("--max_retries must be >= 0");
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Session>> Session::Open(const ConnectionOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  std::unique_ptr<Session> session(new Session());
  ClientOptions client_options;
  client_options.token = options.token;
  client_options.max_retries = options.max_retries;
  if (options.server.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(options.data_dir, ec);
    if (ec) {
      return absl::FailedPreconditionError(absl::StrCat(
          "cannot create data dir '", options.data_dir, "': ", ec.message(),
          "; pass --data_dir=DIR"));
    }
    auto server = StartEmbeddedServer(options.data_dir);
    if (!server.ok()) return Annotate(server.status(), "starting the embedded server");
    session->server_ = *std::move(server);
    client_options.server = session->server_->address();
  } else {
    client_options.server = options.server;
    client_options.tls = options.tls;
    client_options.tls_ca_file = options.tls_ca_file;
  }
  ASSIGN_OR_RETURN(session->client_, AvatarClient::Connect(client_options));
  return session;
}

Session::~Session() {
  client_.reset();
  if (server_) server_->Shutdown();
  server_.reset();
}

}  // namespace avatar

// The half of avatarctl that needs the backend's libraries (libtorch, OpenCV, dlib, ...): the
// all-in-one server it runs in-process when there is no --server, and the local commands.
//
// Two binaries share everything else (main.cc, the SDK, the commands):
//   avatarctl-embedded links embedded.cc and runs every command line itself;
//   avatarctl links handoff.cc: it runs the remote commands (--server) with gRPC and the SDK
//   only, and replaces itself (execv) with avatarctl-embedded for the others, so that a
//   status poll against a remote server does not load libtorch (docs/PERFORMANCE.md).
#ifndef AVATAR_CLIENTS_AVATARCTL_EMBEDDED_H_
#define AVATAR_CLIENTS_AVATARCTL_EMBEDDED_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace avatar {

// What a Session needs of the embedded server (services/avatard/server.h's AvatarServer,
// without its headers).
class EmbeddedServer {
 public:
  virtual ~EmbeddedServer() = default;
  // "127.0.0.1:PORT".
  virtual const std::string& address() const = 0;
  // Checkpoints running jobs (they resume when a server next opens the data dir) and stops.
  virtual void Shutdown() = 0;
};

// True when this binary runs the embedded server and the local commands itself.
bool EmbeddedServerAvailable();

// Process-wide set-up before anything runs (avatard's torch allocator in avatarctl-embedded;
// nothing in avatarctl).
void InitProcess();

// The all-in-one server on loopback, its data under data_dir (which exists).
// UNIMPLEMENTED in avatarctl.
absl::StatusOr<std::unique_ptr<EmbeddedServer>> StartEmbeddedServer(const std::string& data_dir);

// avatarctl: execs avatarctl-embedded with args (the command line after the program name)
// and returns only if that fails, with exit code 2 and the reason on stderr. The binary is
// $AVATARCTL_EMBEDDED, else avatarctl-embedded in this executable's folder.
// avatarctl-embedded never calls it (it answers INTERNAL, exit 1).
int HandOff(const std::vector<std::string>& args);

}  // namespace avatar

#endif  // AVATAR_CLIENTS_AVATARCTL_EMBEDDED_H_

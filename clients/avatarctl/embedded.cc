// avatarctl-embedded's half of embedded.h: the in-process server and the local commands
// (local_commands.cc) are linked in.
#include "clients/avatarctl/embedded.h"

#include <memory>
#include <utility>

#include "clients/avatarctl/cli_args.h"
#include "common/util/torch_cpu_cache.h"
#include "services/avatard/server.h"

namespace avatar {
namespace {

class InProcessServer : public EmbeddedServer {
 public:
  explicit InProcessServer(std::unique_ptr<AvatarServer> server) : server_(std::move(server)) {}
  const std::string& address() const override { return server_->address(); }
  void Shutdown() override { server_->Shutdown(); }

 private:
  std::unique_ptr<AvatarServer> server_;
};

}  // namespace

bool EmbeddedServerAvailable() { return true; }

void InitProcess() {
  // The embedded server trains and runs networks here: tensors come from the caching
  // allocator, as in avatard (common/util/torch_cpu_cache.h).
  InstallTorchCpuCache().IgnoreError();
}

absl::StatusOr<std::unique_ptr<EmbeddedServer>> StartEmbeddedServer(
    const std::string& data_dir) {
  ServerOptions options;
  options.mode = "all";
  options.listen = "127.0.0.1:0";
  options.data_dir = data_dir;
  absl::StatusOr<std::unique_ptr<AvatarServer>> server = StartAvatarServer(options);
  if (!server.ok()) return server.status();
  return std::make_unique<InProcessServer>(*std::move(server));
}

int HandOff(const std::vector<std::string>&) {
  cli::PrintError(absl::InternalError("avatarctl-embedded has nothing to hand off to"));
  return cli::kExitFailure;
}

}  // namespace avatar

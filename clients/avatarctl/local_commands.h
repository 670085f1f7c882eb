// avatarctl commands that run locally on library code, without any server: `analyze`
// (face analysis of an image or video), `render` (the template head at a pose and
// expression) and `export-template` (the template head as GLB). Their names, usage and flags
// (local_command_table.cc) are in both binaries; running them (local_commands.cc) only in
// avatarctl-embedded, which links the libraries (see embedded.h).
#ifndef AVATAR_CLIENTS_AVATARCTL_LOCAL_COMMANDS_H_
#define AVATAR_CLIENTS_AVATARCTL_LOCAL_COMMANDS_H_

#include <string>
#include <vector>

#include "clients/avatarctl/cli_args.h"

namespace avatar {

struct LocalCommandInfo {
  const char* name;
  const char* usage;
  const char* help;
  cli::FlagSpec spec;
};

// The entry for "analyze", "render" or "export-template"; null for any other name.
const LocalCommandInfo* FindLocalCommand(const std::string& command);

// True for "analyze", "render" and "export-template".
bool IsLocalCommand(const std::string& command);

// One line per local command for the top-level --help.
std::string LocalCommandsHelp();

// Parses args (after the command name) and runs the command. Returns the process exit code:
// 0 success, 1 failure, 2 usage error. Errors go to stderr as "CODE: message".
int RunLocalCommand(const std::string& command, const std::vector<std::string>& args);

}  // namespace avatar

#endif  // AVATAR_CLIENTS_AVATARCTL_LOCAL_COMMANDS_H_

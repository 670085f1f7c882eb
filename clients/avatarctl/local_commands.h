// avatarctl commands that run locally on library code, without any server: `analyze`
// (face analysis of an image or video), `render` (the template head at a pose and
// expression) and `export-template` (the template head as GLB). Each is compiled in only
// when its library is part of the build; otherwise it answers UNIMPLEMENTED (exit code 2).
#ifndef AVATAR_CLIENTS_AVATARCTL_LOCAL_COMMANDS_H_
#define AVATAR_CLIENTS_AVATARCTL_LOCAL_COMMANDS_H_

#include <string>
#include <vector>

namespace avatar {

// True for "analyze", "render" and "export-template".
bool IsLocalCommand(const std::string& command);

// Parses args (after the command name) and runs the command. Returns the process exit code:
// 0 success, 1 failure, 2 usage error or command not in this build. Errors go to stderr as
// "CODE: message".
int RunLocalCommand(const std::string& command, const std::vector<std::string>& args);

// One line per local command for the top-level --help.
std::string LocalCommandsHelp();

}  // namespace avatar

#endif  // AVATAR_CLIENTS_AVATARCTL_LOCAL_COMMANDS_H_

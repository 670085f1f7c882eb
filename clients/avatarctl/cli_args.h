// A small command-line parser for avatarctl: `--name=value`, `--name value`, `-o value`,
// boolean `--name` / `--name=true|false`, and `--` to end flags. Only main() and the
// local-command dispatcher use it; commands receive filled Options structs.
#ifndef AVATAR_CLIENTS_AVATARCTL_CLI_ARGS_H_
#define AVATAR_CLIENTS_AVATARCTL_CLI_ARGS_H_

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace avatar {
namespace cli {

struct FlagSpec {
  // Flags that take a value, by name without dashes ("o", "server", "idempotency_key").
  std::set<std::string> value_flags;
  // Flags that are true when present.
  std::set<std::string> bool_flags;
};

struct ParsedArgs {
  std::vector<std::string> positional;
  std::map<std::string, std::string> values;
  std::set<std::string> bools;
  bool help = false;  // --help or -h was given.

  bool Has(const std::string& name) const { return values.count(name) > 0; }
  std::string Get(const std::string& name, const std::string& fallback = "") const;
  bool Bool(const std::string& name) const { return bools.count(name) > 0; }
  // Typed getters: INVALID_ARGUMENT naming the flag when the value does not parse.
  absl::StatusOr<int64_t> GetInt(const std::string& name, int64_t fallback) const;
  absl::StatusOr<double> GetDouble(const std::string& name, double fallback) const;
};

// Parses args (without the program and command names). `command` is used in messages.
// If stop_at_positional, parsing ends at the first positional argument, which is returned
// with everything after it in `positional` (for the global flags before a command).
absl::StatusOr<ParsedArgs> Parse(const std::vector<std::string>& args, const FlagSpec& spec,
                                 const std::string& command, bool stop_at_positional = false);

// Process exit codes: success, a failed operation, a usage error / command not built.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;

// Prints "CODE: message" (e.g. "NOT_FOUND: job job_... not found") on stderr.
void PrintError(const absl::Status& status);

// INVALID_ARGUMENT unless positional.size() is within [min_count, max_count] (-1: any).
absl::Status ExpectPositional(const ParsedArgs& parsed, const std::string& command,
                              int min_count, int max_count, const std::string& usage);

}  // namespace cli
}  // namespace avatar

#endif  // AVATAR_CLIENTS_AVATARCTL_CLI_ARGS_H_

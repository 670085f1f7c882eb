#include "clients/avatarctl/cli_args.h"

#include <cstdio>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/match.h"

namespace avatar {
namespace cli {

std::string ParsedArgs::Get(const std::string& name, const std::string& fallback) const {
  auto it = values.find(name);
  return it == values.end() ? fallback : it->second;
}

absl::StatusOr<int64_t> ParsedArgs::GetInt(const std::string& name, int64_t fallback) const {
  auto it = values.find(name);
  if (it == values.end()) return fallback;
  int64_t value = 0;
  if (!absl::SimpleAtoi(it->second, &value)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--", name, " needs an integer, got '", it->second, "'"));
  }
  return value;
}

absl::StatusOr<double> ParsedArgs::GetDouble(const std::string& name, double fallback) const {
  auto it = values.find(name);
  if (it == values.end()) return fallback;
  double value = 0;
  if (!absl::SimpleAtod(it->second, &value)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--", name, " needs a number, got '", it->second, "'"));
  }
  return value;
}

absl::StatusOr<ParsedArgs> Parse(const std::vector<std::string>& args, const FlagSpec& spec,
                                 const std::string& command, bool stop_at_positional) {
  ParsedArgs parsed;
  const std::string help_hint =
      command.empty() ? "see avatarctl --help" : absl::StrCat("see avatarctl ", command, " --help");
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg == "--") {
      parsed.positional.insert(parsed.positional.end(), args.begin() + i + 1, args.end());
      break;
    }
    if (arg.size() < 2 || arg[0] != '-') {
      if (stop_at_positional) {
        parsed.positional.insert(parsed.positional.end(), args.begin() + i, args.end());
        break;
      }
      parsed.positional.push_back(arg);
      continue;
    }
    if (arg == "--help" || arg == "-h") {
      parsed.help = true;
      continue;
    }
    // "-o" and "--o" both name flag "o".
    std::string body = absl::StartsWith(arg, "--") ? arg.substr(2) : arg.substr(1);
    std::string name = body;
    std::string value;
    bool has_value = false;
    if (auto eq = body.find('='); eq != std::string::npos) {
      name = body.substr(0, eq);
      value = body.substr(eq + 1);
      has_value = true;
    }
    if (spec.bool_flags.count(name)) {
      if (has_value && value != "true" && value != "false") {
        return absl::InvalidArgumentError(
            absl::StrCat("--", name, " is a boolean flag: use --", name, " or --", name,
                         "=false"));
      }
      if (!has_value || value == "true") {
        parsed.bools.insert(name);
      } else {
        parsed.bools.erase(name);
      }
      continue;
    }
    if (!spec.value_flags.count(name)) {
      return absl::InvalidArgumentError(absl::StrCat("unknown flag '", arg, "'",
                                                     command.empty() ? "" : " for ", command,
                                                     "; ", help_hint));
    }
    if (!has_value) {
      if (i + 1 >= args.size()) {
        return absl::InvalidArgumentError(
            absl::StrCat("flag '", arg, "' needs a value; ", help_hint));
      }
      value = args[++i];
    }
    parsed.values[name] = value;
  }
  return parsed;
}

void PrintError(const absl::Status& status) {
  std::fprintf(stderr, "%s: %s\n", absl::StatusCodeToString(status.code()).c_str(),
               std::string(status.message()).c_str());
  std::fflush(stderr);
}

absl::Status ExpectPositional(const ParsedArgs& parsed, const std::string& command,
                              int min_count, int max_count, const std::string& usage) {
  const int n = static_cast<int>(parsed.positional.size());
  if (n < min_count || (max_count >= 0 && n > max_count)) {
    return absl::InvalidArgumentError(absl::StrCat(
        command, ": expected ",
        min_count == max_count ? absl::StrCat(min_count)
                               : max_count < 0 ? absl::StrCat("at least ", min_count)
                                               : absl::StrCat(min_count, " to ", max_count),
        " argument(s), got ", n, "; usage: ", usage));
  }
  return absl::OkStatus();
}

}  // namespace cli
}  // namespace avatar

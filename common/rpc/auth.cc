#include "common/rpc/auth.h"

#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace avatar {
namespace {

bool ValidTenant(absl::string_view t) {
  if (t.empty() || t.size() > 64) return false;
  for (char c : t) {
    if (!(absl::ascii_islower(c) || absl::ascii_isdigit(c) || c == '_' || c == '-')) return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<TokenAuthenticator> TokenAuthenticator::FromString(const std::string& text) {
  TokenAuthenticator auth;
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_no;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> parts = absl::StrSplit(line, ' ', absl::SkipWhitespace());
    if (parts.size() != 2) {
      return absl::InvalidArgumentError(
          absl::StrCat("auth tokens line ", line_no, ": expected '<token> <tenant>'"));
    }
    if (parts[0].size() < 16) {
      return absl::InvalidArgumentError(
          absl::StrCat("auth tokens line ", line_no, ": token shorter than 16 characters"));
    }
    if (!ValidTenant(parts[1])) {
      return absl::InvalidArgumentError(absl::StrCat(
          "auth tokens line ", line_no, ": tenant '", parts[1], "' must match [a-z0-9_-]{1,64}"));
    }
    auth.tenants_[parts[0]] = parts[1];
  }
  if (auth.tenants_.empty()) {
    return absl::InvalidArgumentError("auth tokens file has no tokens");
  }
  return auth;
}

absl::StatusOr<TokenAuthenticator> TokenAuthenticator::FromFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read auth tokens file ", path));
  std::stringstream ss;
  ss << in.rdbuf();
  return FromString(ss.str());
}

absl::StatusOr<std::string> TokenAuthenticator::Authenticate(
    const grpc::ServerContextBase& context) const {
  if (!enabled()) return std::string("default");
  const auto& md = context.client_metadata();
  auto it = md.find("authorization");
  if (it == md.end()) {
    return absl::UnauthenticatedError("missing 'authorization: Bearer <token>' metadata");
  }
  absl::string_view value(it->second.data(), it->second.size());
  if (!absl::ConsumePrefix(&value, "Bearer ")) {
    return absl::UnauthenticatedError("authorization metadata must be 'Bearer <token>'");
  }
  auto t = tenants_.find(std::string(value));
  if (t == tenants_.end()) return absl::UnauthenticatedError("unknown token");
  return t->second;
}

grpc::Status CheckInternalToken(const grpc::ServerContext& context, const std::string& token) {
  if (token.empty()) return grpc::Status::OK;
  auto it = context.client_metadata().find("authorization");
  if (it == context.client_metadata().end() ||
      absl::string_view(it->second.data(), it->second.size()) != absl::StrCat("Bearer ", token)) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "internal token required");
  }
  return grpc::Status::OK;
}

}  // namespace avatar

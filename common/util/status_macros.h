// RETURN_IF_ERROR / ASSIGN_OR_RETURN for absl::Status code: Abseil 20220623 (Debian 12) ships
// neither, so the project defines them once here.
#ifndef AVATAR_COMMON_UTIL_STATUS_MACROS_H_
#define AVATAR_COMMON_UTIL_STATUS_MACROS_H_

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define AVATAR_STATUS_CONCAT_INNER_(a, b) a##b
#define AVATAR_STATUS_CONCAT_(a, b) AVATAR_STATUS_CONCAT_INNER_(a, b)

// Evaluates expr (an absl::Status) and returns it from the enclosing function if not OK.
#define RETURN_IF_ERROR(expr)                                 \
  do {                                                        \
    ::absl::Status avatar_status_ = (expr);                   \
    if (!avatar_status_.ok()) return avatar_status_;          \
  } while (0)

// ASSIGN_OR_RETURN(lhs, rexpr): rexpr is an absl::StatusOr<T>; on error returns its status,
// otherwise moves the value into lhs (which may be a declaration: `auto x`).
#define ASSIGN_OR_RETURN(lhs, rexpr) \
  AVATAR_ASSIGN_OR_RETURN_IMPL_(AVATAR_STATUS_CONCAT_(avatar_statusor_, __LINE__), lhs, rexpr)

#define AVATAR_ASSIGN_OR_RETURN_IMPL_(statusor, lhs, rexpr) \
  auto statusor = (rexpr);                                  \
  if (!statusor.ok()) return std::move(statusor).status();  \
  lhs = std::move(statusor).value()

namespace avatar {

// Returns `status` with `context: ` prepended to its message, same code.
absl::Status Annotate(const absl::Status& status, absl::string_view context);

}  // namespace avatar

#endif  // AVATAR_COMMON_UTIL_STATUS_MACROS_H_

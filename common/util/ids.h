// Random identifiers for videos, jobs and avatars: a short prefix plus 16 random hex digits.
#ifndef AVATAR_COMMON_UTIL_IDS_H_
#define AVATAR_COMMON_UTIL_IDS_H_

#include <string>

#include "absl/strings/string_view.h"

namespace avatar {

// E.g. NewId("job") -> "job_3f9a0c1d2b4e5f60".
std::string NewId(absl::string_view prefix);

// True if `id` has the shape NewId produces for `prefix`.
bool IsWellFormedId(absl::string_view id, absl::string_view prefix);

}  // namespace avatar

#endif  // AVATAR_COMMON_UTIL_IDS_H_

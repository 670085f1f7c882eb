// libtorch glue shared by the libraries that train or run networks (common/deepfake,
// common/regress): exceptions to Status, the intra-op thread count, archives to/from bytes.
// Includes <torch/torch.h>: only for .cc files of those libraries, never public headers.
#ifndef AVATAR_COMMON_UTIL_TORCH_UTIL_H_
#define AVATAR_COMMON_UTIL_TORCH_UTIL_H_

#include <functional>
#include <string>

#include <torch/torch.h>

#include "absl/status/status.h"

namespace avatar {

// Runs fn, converting torch/std exceptions into an INTERNAL status with context.
absl::Status TorchCall(const char* context, const std::function<void()>& fn);

// torch intra-op threads (0 = all cores); a no-op when already set.
void SetTorchThreads(int num_threads);

// Serialises an archive to bytes / parses bytes into one (torch's zip/pickle format).
std::string ArchiveToBytes(torch::serialize::OutputArchive& archive);
void ArchiveFromBytes(const std::string& bytes, torch::serialize::InputArchive& archive);

}  // namespace avatar

#endif  // AVATAR_COMMON_UTIL_TORCH_UTIL_H_

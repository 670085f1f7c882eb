#include "common/util/allocator.h"

#include "absl/strings/str_cat.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace avatar {

absl::Status AllocatorOptions::Validate() const {
  if (trim_threshold_bytes < 0) {
    return absl::InvalidArgumentError("trim_threshold_bytes must be >= 0");
  }
  if (trim_threshold_bytes == 0) return absl::OkStatus();
  constexpr int64_t kMaxMmapThreshold = int64_t{32} << 20;  // glibc's HEAP_MAX_SIZE / 2
  if (mmap_threshold_bytes <= 0 || mmap_threshold_bytes > kMaxMmapThreshold) {
    return absl::InvalidArgumentError(absl::StrCat(
        "mmap_threshold_bytes must be in (0, ", kMaxMmapThreshold, "], got ",
        mmap_threshold_bytes));
  }
  if (mmap_threshold_bytes > trim_threshold_bytes) {
    return absl::InvalidArgumentError(absl::StrCat(
        "mmap_threshold_bytes (", mmap_threshold_bytes, ") must not exceed trim_threshold_bytes (",
        trim_threshold_bytes, ")"));
  }
  if (trim_threshold_bytes > (int64_t{1} << 31) - 1) {
    return absl::InvalidArgumentError("trim_threshold_bytes must be < 2 GiB");
  }
  return absl::OkStatus();
}

absl::Status ConfigureAllocator(const AllocatorOptions& options) {
  if (absl::Status st = options.Validate(); !st.ok()) return st;
  if (options.trim_threshold_bytes == 0) return absl::OkStatus();
#if defined(__GLIBC__)
  // Setting either threshold also turns off glibc's dynamic adjustment of both.
  if (mallopt(M_MMAP_THRESHOLD, static_cast<int>(options.mmap_threshold_bytes)) != 1 ||
      mallopt(M_TRIM_THRESHOLD, static_cast<int>(options.trim_threshold_bytes)) != 1) {
    return absl::InternalError("mallopt refused the allocator thresholds");
  }
  return absl::OkStatus();
#else
  return absl::UnimplementedError("allocator thresholds need glibc's mallopt");
#endif
}

}  // namespace avatar

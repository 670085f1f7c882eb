// Process-wide heap settings for the server binaries.
//
// glibc's malloc hands freed memory back to the kernel as soon as the free space at the top
// of an arena exceeds a threshold that starts at 128 KiB (per-thread arenas shrink with
// madvise(MADV_DONTNEED)), and it serves blocks above a (dynamically rising) threshold with a
// fresh mmap. A server that streams megabyte messages (gRPC read slices, protobuf bytes
// fields, object-store buffers) then page-faults every buffer it touches again: on the 2-vCPU
// development VM a 1 MiB-chunk upload spent about a third of its CPU time in page faults and
// ran at ~250 MB/s; with the thresholds below it runs at ~500 MB/s (docs/PERFORMANCE.md).
// The price is that up to `trim_threshold_bytes` of free heap per arena stays mapped.
#ifndef AVATAR_COMMON_UTIL_ALLOCATOR_H_
#define AVATAR_COMMON_UTIL_ALLOCATOR_H_

#include <cstdint>

#include "absl/status/status.h"

namespace avatar {

struct AllocatorOptions {
  // Free heap kept per arena before malloc returns memory to the kernel; 0 keeps glibc's
  // default (dynamic) behaviour and ignores mmap_threshold_bytes too.
  int64_t trim_threshold_bytes = int64_t{64} << 20;
  // Blocks at least this large get their own mmap (and are unmapped on free). Must be
  // ≤ trim_threshold_bytes; glibc caps it at 32 MiB on 64-bit.
  int64_t mmap_threshold_bytes = int64_t{32} << 20;

  absl::Status Validate() const;
};

// Applies `options` to this process's allocator. Call once, early in main(), before threads
// start. A platform without glibc's mallopt returns UNIMPLEMENTED (the caller may go on).
absl::Status ConfigureAllocator(const AllocatorOptions& options);

}  // namespace avatar

#endif  // AVATAR_COMMON_UTIL_ALLOCATOR_H_

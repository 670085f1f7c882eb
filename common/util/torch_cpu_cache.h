// A caching CPU allocator for libtorch tensors.
//
// libtorch's default CPU allocator calls posix_memalign/free for every tensor. A training
// step allocates and frees the same few hundred activation and gradient buffers each
// iteration; glibc serves the large ones with a fresh mmap and unmaps them on free, so every
// step page-faults its whole working set in again. On the 2-vCPU development VM a 128²
// deepfake step spent about a quarter of its time in the kernel's page-fault path and ran at
// 0.20 it/s; with this cache it runs at ~0.5 it/s (docs/PERFORMANCE.md, issue #5).
//
// Freed blocks of at least `min_cached_bytes` are kept in free lists keyed by a rounded size
// class (at most 1/8 larger than the request) and handed out again; blocks are never split
// or merged. Up to `max_cached_bytes` of free blocks stay mapped; beyond that, frees go back
// to malloc. ReleaseTorchCpuCache() returns every free block (e.g. after a training stage).
//
// Deliberately free of torch headers: main() functions include it.
#ifndef AVATAR_COMMON_UTIL_TORCH_CPU_CACHE_H_
#define AVATAR_COMMON_UTIL_TORCH_CPU_CACHE_H_

#include <cstdint>
#include <utility>

#include "absl/cleanup/cleanup.h"
#include "absl/status/status.h"

namespace avatar {

struct TorchCpuCacheOptions {
  // Smaller blocks bypass the cache (glibc's arenas serve them without mmap).
  int64_t min_cached_bytes = int64_t{64} << 10;
  // Free blocks kept at most; 0 disables caching (every free goes back to malloc).
  int64_t max_cached_bytes = int64_t{4} << 30;

  absl::Status Validate() const;
};

struct TorchCpuCacheStats {
  int64_t hits = 0;            // allocations served from a free list
  int64_t misses = 0;          // cacheable allocations that had to call malloc
  int64_t uncached = 0;        // allocations below min_cached_bytes
  int64_t cached_bytes = 0;    // free blocks held now
  int64_t in_use_bytes = 0;    // cacheable blocks handed out and not yet freed
  int64_t peak_in_use_bytes = 0;
};

// Makes the cache libtorch's CPU allocator for every tensor allocated afterwards (tensors
// that exist keep their own deleters). Call in main(), before training or inference starts;
// calling again only updates the options. INVALID_ARGUMENT on bad options.
absl::Status InstallTorchCpuCache(const TorchCpuCacheOptions& options = {});

// Whether InstallTorchCpuCache has run in this process.
bool TorchCpuCacheInstalled();

TorchCpuCacheStats GetTorchCpuCacheStats();

// Frees every cached (free) block; blocks in use are unaffected. Safe to call at any time,
// also when the cache was never installed. The stages call it when they end; a training
// stage running at the same time in another job then re-allocates (and page-faults) the
// blocks it had freed, once.
void ReleaseTorchCpuCache();

// `fn` wrapped so that ReleaseTorchCpuCache() runs each time it returns, also on error: a
// stage body whose networks leave blocks in the cache gives them back when the stage ends.
template <typename Fn>
auto ReleasingTorchCpuCache(Fn fn) {
  return [fn = std::move(fn)](auto&&... args) -> decltype(auto) {
    absl::Cleanup release = [] { ReleaseTorchCpuCache(); };
    return fn(std::forward<decltype(args)>(args)...);
  };
}

}  // namespace avatar

#endif  // AVATAR_COMMON_UTIL_TORCH_CPU_CACHE_H_

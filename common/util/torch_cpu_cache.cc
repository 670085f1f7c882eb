#include "common/util/torch_cpu_cache.h"

#include <c10/core/Allocator.h>
#include <c10/core/CPUAllocator.h>

#include <algorithm>
#include <cstdlib>
#include <new>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/numeric/bits.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"

namespace avatar {
namespace {

// Every block carries a header of kHeader bytes in front of the data (kept 64-byte aligned,
// as libtorch's vectorised kernels expect) holding its size class; 0 marks an uncached block.
constexpr size_t kAlignment = 64;
constexpr size_t kHeader = 64;

// The size class of a cacheable request: rounded up to an eighth of its power of two.
size_t SizeClass(size_t n) {
  const size_t p = absl::bit_floor(n);
  const size_t step = std::max<size_t>(p / 8, kAlignment);
  return (n + step - 1) / step * step;
}

class CachingCpuAllocator final : public c10::Allocator {
 public:
  c10::DataPtr allocate(size_t n) const override {
    if (n == 0) return {nullptr, nullptr, &Delete, c10::Device(c10::DeviceType::CPU)};
    void* data = const_cast<CachingCpuAllocator*>(this)->Allocate(n);
    return {data, data, &Delete, c10::Device(c10::DeviceType::CPU)};
  }
  c10::DeleterFnPtr raw_deleter() const override { return &Delete; }

  void SetOptions(const TorchCpuCacheOptions& options) {
    absl::MutexLock lock(&mu_);
    options_ = options;
    TrimLocked(static_cast<size_t>(options_.max_cached_bytes));
  }

  TorchCpuCacheStats Stats() {
    absl::MutexLock lock(&mu_);
    return stats_;
  }

  void Release() {
    absl::MutexLock lock(&mu_);
    TrimLocked(0);
  }

  static CachingCpuAllocator& Get() {
    // Never destroyed: tensors may be freed during static destruction.
    static auto* allocator = new CachingCpuAllocator();
    return *allocator;
  }

 private:
  static void Delete(void* data) {
    if (data != nullptr) Get().Free(data);
  }

  static size_t& HeaderOf(void* data) {
    return *reinterpret_cast<size_t*>(static_cast<char*>(data) - kHeader);
  }

  void* Allocate(size_t n) {
    size_t size_class = 0;
    {
      absl::MutexLock lock(&mu_);
      if (static_cast<int64_t>(n) >= options_.min_cached_bytes && options_.max_cached_bytes > 0) {
        size_class = SizeClass(n);
        auto it = free_.find(size_class);
        if (it != free_.end() && !it->second.empty()) {
          void* data = it->second.back();
          it->second.pop_back();
          ++stats_.hits;
          stats_.cached_bytes -= static_cast<int64_t>(size_class);
          AddInUseLocked(size_class);
          return data;
        }
        ++stats_.misses;
        AddInUseLocked(size_class);
      } else {
        ++stats_.uncached;
      }
    }
    void* base = nullptr;
    const size_t bytes = (size_class != 0 ? size_class : n) + kHeader;
    if (posix_memalign(&base, kAlignment, bytes) != 0 || base == nullptr) {
      if (size_class != 0) {
        absl::MutexLock lock(&mu_);
        stats_.in_use_bytes -= static_cast<int64_t>(size_class);
      }
      throw std::bad_alloc();
    }
    void* data = static_cast<char*>(base) + kHeader;
    HeaderOf(data) = size_class;
    return data;
  }

  void Free(void* data) {
    const size_t size_class = HeaderOf(data);
    if (size_class != 0) {
      absl::MutexLock lock(&mu_);
      stats_.in_use_bytes -= static_cast<int64_t>(size_class);
      if (stats_.cached_bytes + static_cast<int64_t>(size_class) <= options_.max_cached_bytes) {
        free_[size_class].push_back(data);
        stats_.cached_bytes += static_cast<int64_t>(size_class);
        return;
      }
    }
    std::free(static_cast<char*>(data) - kHeader);
  }

  void AddInUseLocked(size_t size_class) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    stats_.in_use_bytes += static_cast<int64_t>(size_class);
    stats_.peak_in_use_bytes = std::max(stats_.peak_in_use_bytes, stats_.in_use_bytes);
  }

  // Frees cached blocks, largest classes first, until at most `keep` bytes stay cached.
  void TrimLocked(size_t keep) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (static_cast<size_t>(stats_.cached_bytes) <= keep) return;
    std::vector<size_t> classes;
    for (const auto& [size_class, blocks] : free_) classes.push_back(size_class);
    std::sort(classes.rbegin(), classes.rend());
    for (size_t size_class : classes) {
      std::vector<void*>& blocks = free_[size_class];
      while (!blocks.empty() && static_cast<size_t>(stats_.cached_bytes) > keep) {
        std::free(static_cast<char*>(blocks.back()) - kHeader);
        blocks.pop_back();
        stats_.cached_bytes -= static_cast<int64_t>(size_class);
      }
      if (blocks.empty()) free_.erase(size_class);
    }
  }

  absl::Mutex mu_;
  TorchCpuCacheOptions options_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<size_t, std::vector<void*>> free_ ABSL_GUARDED_BY(mu_);
  TorchCpuCacheStats stats_ ABSL_GUARDED_BY(mu_);
};

bool g_installed = false;  // written once in main(), before threads start
absl::Mutex g_install_mu;

}  // namespace

absl::Status TorchCpuCacheOptions::Validate() const {
  if (min_cached_bytes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("min_cached_bytes must be >= 1, got ", min_cached_bytes));
  }
  if (max_cached_bytes < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_cached_bytes must be >= 0, got ", max_cached_bytes));
  }
  return absl::OkStatus();
}

absl::Status InstallTorchCpuCache(const TorchCpuCacheOptions& options) {
  if (absl::Status st = options.Validate(); !st.ok()) return st;
  CachingCpuAllocator& allocator = CachingCpuAllocator::Get();
  allocator.SetOptions(options);
  absl::MutexLock lock(&g_install_mu);
  if (!g_installed) {
    // Priority above the default allocator's (0), so a later default registration cannot win.
    c10::SetCPUAllocator(&allocator, /*priority=*/10);
    g_installed = true;
  }
  return absl::OkStatus();
}

bool TorchCpuCacheInstalled() {
  absl::MutexLock lock(&g_install_mu);
  return g_installed;
}

TorchCpuCacheStats GetTorchCpuCacheStats() { return CachingCpuAllocator::Get().Stats(); }

void ReleaseTorchCpuCache() { CachingCpuAllocator::Get().Release(); }

}  // namespace avatar

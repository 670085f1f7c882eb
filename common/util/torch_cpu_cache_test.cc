#include "common/util/torch_cpu_cache.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "absl/status/statusor.h"

#include <thread>
#include <vector>

namespace avatar {
namespace {

TEST(TorchCpuCacheTest, ValidatesOptions) {
  TorchCpuCacheOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.min_cached_bytes = 0;
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(InstallTorchCpuCache(o).code(), absl::StatusCode::kInvalidArgument);
  o = TorchCpuCacheOptions();
  o.max_cached_bytes = -1;
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
}

TEST(TorchCpuCacheTest, ReusesFreedBlocksAndKeepsValuesRight) {
  ASSERT_TRUE(InstallTorchCpuCache().ok());
  EXPECT_TRUE(TorchCpuCacheInstalled());
  ReleaseTorchCpuCache();
  const TorchCpuCacheStats before = GetTorchCpuCacheStats();

  void* first = nullptr;
  {
    torch::Tensor t = torch::full({1 << 18}, 3.0f);  // 1 MiB
    first = t.data_ptr();
    EXPECT_EQ(reinterpret_cast<uintptr_t>(first) % 64, 0u);
    EXPECT_FLOAT_EQ(t.sum().item<float>(), 3.0f * (1 << 18));
    EXPECT_GE(GetTorchCpuCacheStats().in_use_bytes, before.in_use_bytes + (1 << 20));
  }
  TorchCpuCacheStats freed = GetTorchCpuCacheStats();
  EXPECT_EQ(freed.in_use_bytes, before.in_use_bytes);
  EXPECT_GE(freed.cached_bytes, 1 << 20);

  // A slightly smaller request of the same size class gets the very same block back.
  torch::Tensor again = torch::ones({(1 << 18) - 1000});
  EXPECT_EQ(again.data_ptr(), first);
  EXPECT_FLOAT_EQ(again.sum().item<float>(), static_cast<float>((1 << 18) - 1000));
  TorchCpuCacheStats after = GetTorchCpuCacheStats();
  EXPECT_GT(after.hits, before.hits);
  EXPECT_GE(after.misses, before.misses + 1);

  // Small tensors bypass the cache.
  torch::Tensor small = torch::zeros({16});
  EXPECT_GT(GetTorchCpuCacheStats().uncached, after.uncached);
}

TEST(TorchCpuCacheTest, CapAndReleaseReturnMemory) {
  ASSERT_TRUE(InstallTorchCpuCache().ok());
  { torch::Tensor t = torch::empty({1 << 20}); }  // 4 MiB, now cached
  EXPECT_GE(GetTorchCpuCacheStats().cached_bytes, 4 << 20);
  ReleaseTorchCpuCache();
  EXPECT_EQ(GetTorchCpuCacheStats().cached_bytes, 0);

  TorchCpuCacheOptions capped;
  capped.max_cached_bytes = 1 << 20;  // 1 MiB: a 4 MiB block is not kept
  ASSERT_TRUE(InstallTorchCpuCache(capped).ok());
  { torch::Tensor t = torch::empty({1 << 20}); }
  EXPECT_EQ(GetTorchCpuCacheStats().cached_bytes, 0);
  { torch::Tensor t = torch::empty({1 << 17}); }  // 512 KiB fits under the cap
  EXPECT_GT(GetTorchCpuCacheStats().cached_bytes, 0);
  EXPECT_LE(GetTorchCpuCacheStats().cached_bytes, 1 << 20);
  ASSERT_TRUE(InstallTorchCpuCache().ok());  // back to the defaults
}

TEST(TorchCpuCacheTest, ReleasingWrapperReleasesAfterEachCall) {
  ASSERT_TRUE(InstallTorchCpuCache().ok());
  ReleaseTorchCpuCache();
  float sum = 0;
  auto body = ReleasingTorchCpuCache([&](int scale) -> absl::StatusOr<float> {
    {
      torch::Tensor t = torch::full({1 << 18}, 1.0f);  // 1 MiB, freed into the cache
      sum = t.sum().item<float>();
    }
    EXPECT_GE(GetTorchCpuCacheStats().cached_bytes, 1 << 20);
    if (scale < 0) return absl::InvalidArgumentError("negative scale");
    return static_cast<float>(scale) * sum;
  });
  absl::StatusOr<float> ok = body(2);
  ASSERT_TRUE(ok.ok());
  EXPECT_FLOAT_EQ(*ok, 2.0f * (1 << 18));
  EXPECT_EQ(GetTorchCpuCacheStats().cached_bytes, 0);
  absl::StatusOr<float> failed = body(-1);  // released on the error path too
  EXPECT_EQ(failed.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GetTorchCpuCacheStats().cached_bytes, 0);
}

TEST(TorchCpuCacheTest, ConcurrentTrainingStepsMatchAcrossThreads) {
  ASSERT_TRUE(InstallTorchCpuCache().ok());
  at::set_num_threads(1);
  // The same tiny conv training loop from the same start, run on several threads at once
  // with the cache handing blocks between them: every thread must get the same losses.
  torch::manual_seed(0);
  const torch::Tensor w0 = torch::randn({16, 3, 3, 3}) * 0.1;
  const torch::Tensor x = torch::rand({4, 3, 64, 64});
  auto run = [&](std::vector<float>* losses) {
    torch::Tensor w = w0.clone().requires_grad_(true);
    for (int step = 0; step < 5; ++step) {
      torch::Tensor loss = torch::conv2d(x, w, {}, 1, 1).square().mean();
      loss.backward();
      {
        torch::NoGradGuard no_grad;
        w.sub_(0.1 * w.grad());
        w.grad().zero_();
      }
      losses->push_back(loss.item<float>());
    }
  };
  std::vector<float> reference;
  run(&reference);
  std::vector<std::vector<float>> results(4);
  std::vector<std::thread> threads;
  for (auto& r : results) threads.emplace_back(run, &r);
  for (auto& t : threads) t.join();
  for (const auto& r : results) EXPECT_EQ(r, reference);
  EXPECT_GT(GetTorchCpuCacheStats().hits, 0);
}

}  // namespace
}  // namespace avatar

// Cooperative cancellation and progress reporting shared by long-running work (stages,
// training loops, solvers). Algorithms poll a CancelToken; nothing here knows about RPCs.
#ifndef AVATAR_COMMON_UTIL_CANCEL_H_
#define AVATAR_COMMON_UTIL_CANCEL_H_

#include <atomic>
#include <functional>
#include <string>

#include "absl/status/status.h"

namespace avatar {

class CancelToken {
 public:
  void Cancel() { cancelled_.store(true, std::memory_order_release); }
  bool cancelled() const { return cancelled_.load(std::memory_order_acquire); }
  // CANCELLED status for early return, or OK.
  absl::Status Check() const {
    return cancelled() ? absl::CancelledError("cancelled") : absl::OkStatus();
  }

 private:
  std::atomic<bool> cancelled_{false};
};

// fraction in [0, 1] of the current unit of work; message is for humans.
using ProgressFn = std::function<void(double fraction, const std::string& message)>;

}  // namespace avatar

#endif  // AVATAR_COMMON_UTIL_CANCEL_H_

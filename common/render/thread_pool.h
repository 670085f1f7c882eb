// A small fixed-size thread pool with a blocking ParallelFor, kept alive across renders so
// a render pays for a wake-up, not for thread creation.
#ifndef AVATAR_COMMON_RENDER_THREAD_POOL_H_
#define AVATAR_COMMON_RENDER_THREAD_POOL_H_

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace avatar::render {

class ThreadPool {
 public:
  // num_threads <= 0 means std::thread::hardware_concurrency(). The calling thread also
  // works during ParallelFor, so num_threads - 1 helpers are started.
  explicit ThreadPool(int num_threads);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int num_threads() const { return num_threads_; }
  // Runs fn(i) for i in [0, n), each index exactly once, and returns when all are done.
  // Not reentrant: one ParallelFor at a time per pool.
  void ParallelFor(int n, const std::function<void(int)>& fn);

 private:
  void WorkerLoop();
  void RunItems();

  int num_threads_;
  std::vector<std::thread> workers_;
  std::mutex mu_;
  std::condition_variable work_cv_;
  std::condition_variable done_cv_;
  const std::function<void(int)>* fn_ = nullptr;
  int n_ = 0;
  int next_ = 0;         // next index to hand out (guarded by mu_)
  int busy_ = 0;         // workers inside the current job
  int64_t job_id_ = 0;   // bumps per ParallelFor so workers join each job once
  bool stop_ = false;
};

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_THREAD_POOL_H_

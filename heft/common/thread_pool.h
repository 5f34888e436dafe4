// A fixed pool of worker threads that runs one indexed loop at a time, in the
// EnvPool manner: the caller's thread takes part, work is split into
// contiguous index ranges, and nothing is allocated per call.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <exception>
#include <type_traits>
#include <mutex>
#include <thread>
#include <vector>

namespace heft {

class ThreadPool {
 public:
  // Starts num_threads - 1 workers (the caller is the last thread).
  // num_threads < 1 is treated as 1.
  explicit ThreadPool(int num_threads);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int num_threads() const { return num_threads_; }

  // Calls fn(begin, end, thread_index) on disjoint contiguous ranges covering
  // [0, count) and returns when all are done. thread_index is in
  // [0, num_threads). Not reentrant: one ParallelFor at a time.
  // An exception thrown by fn is rethrown here (the first one). Allocation
  // free: fn is called through a pointer, never copied.
  template <typename Fn>
  void ParallelFor(size_t count, Fn&& fn) {
    using F = std::remove_reference_t<Fn>;
    Run(count, [](void* context, size_t begin, size_t end, int thread) {
      (*static_cast<F*>(context))(begin, end, thread);
    }, const_cast<void*>(static_cast<const void*>(&fn)));
  }

 private:
  using Call = void (*)(void* context, size_t begin, size_t end, int thread);
  void Run(size_t count, Call call, void* context);
  void WorkerLoop(int thread_index);
  void RunShare(int thread_index);

  const int num_threads_;
  std::vector<std::thread> workers_;

  std::mutex mutex_;
  std::condition_variable start_cv_;
  std::condition_variable done_cv_;
  // Guarded by mutex_.
  uint64_t generation_ = 0;
  int pending_ = 0;
  bool stopping_ = false;
  std::exception_ptr error_;
  // Set before generation_ is bumped; read by workers after they see it.
  Call call_ = nullptr;
  void* context_ = nullptr;
  size_t count_ = 0;
};

}  // namespace heft

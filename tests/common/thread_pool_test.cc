#include "heft/common/thread_pool.h"

#include <atomic>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

namespace heft {
namespace {

TEST(ThreadPool, CoversEveryIndexExactlyOnceForAnyThreadCount) {
  for (int threads : {1, 2, 3, 5}) {
    ThreadPool pool(threads);
    for (size_t count : {size_t{1}, size_t{2}, size_t{7}, size_t{100}}) {
      std::vector<std::atomic<int>> hits(count);
      for (int round = 0; round < 20; ++round) {
        pool.ParallelFor(count, [&](size_t begin, size_t end, int thread) {
          ASSERT_GE(thread, 0);
          ASSERT_LT(thread, threads);
          for (size_t i = begin; i < end; ++i) hits[i]++;
        });
      }
      for (size_t i = 0; i < count; ++i) EXPECT_EQ(hits[i].load(), 20) << "threads " << threads << " i " << i;
    }
  }
}

TEST(ThreadPool, RangesAreContiguousAndIndependentOfTiming) {
  ThreadPool pool(3);
  std::vector<int> owner(10, -1);
  pool.ParallelFor(10, [&](size_t begin, size_t end, int thread) {
    for (size_t i = begin; i < end; ++i) owner[i] = thread;
  });
  // Thread k owns [k*10/3, (k+1)*10/3).
  EXPECT_EQ(owner, (std::vector<int>{0, 0, 0, 1, 1, 1, 2, 2, 2, 2}));
}

TEST(ThreadPool, RethrowsTheFirstExceptionAndStaysUsable) {
  ThreadPool pool(2);
  EXPECT_THROW(pool.ParallelFor(4, [](size_t, size_t, int) { throw std::runtime_error("boom"); }),
               std::runtime_error);
  int sum = 0;
  std::atomic<int> atomic_sum{0};
  pool.ParallelFor(4, [&](size_t b, size_t e, int) {
    for (size_t i = b; i < e; ++i) atomic_sum += static_cast<int>(i);
  });
  sum = atomic_sum;
  EXPECT_EQ(sum, 6);
}

}  // namespace
}  // namespace heft

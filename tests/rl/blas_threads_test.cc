#include "heft/rl/blas_threads.h"

#include <gtest/gtest.h>

namespace heft {
namespace {

// The learner acts on one BLAS thread and updates on torch_threads; the
// pool follows each setting (OpenBLAS, as Debian's libtorch links it).
TEST(BlasThreads, ThePoolFollowsEachSetting) {
  if (!SetBlasThreads(1)) GTEST_SKIP() << "no OpenBLAS loaded in this process";
  EXPECT_EQ(BlasThreads(), 1);
  ASSERT_TRUE(SetBlasThreads(2));
  EXPECT_EQ(BlasThreads(), 2);
  ASSERT_TRUE(SetBlasThreads(0));  // clamped to 1
  EXPECT_EQ(BlasThreads(), 1);
}

}  // namespace
}  // namespace heft

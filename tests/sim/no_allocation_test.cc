// VectorEnv::Step allocates nothing: every global operator new in this
// binary is counted, and a stretch of steps (with resets, pushes, payload
// window changes and randomization) must not add to the count.
#include <atomic>
#include <cstdlib>
#include <new>

#include <gtest/gtest.h>

#include "tests/sim/sim_test_util.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace heft {
namespace {

void ExpectStepsDoNotAllocate(bool randomization) {
  auto robot = testing::LoadRobot("g1");
  auto c = DefaultEnvConfig(robot->spec_path());
  c.set_num_envs(4);
  c.set_num_threads(2);
  c.set_initial_progress(1.0);
  c.mutable_payload()->set_window_s(0.3);
  c.mutable_randomization()->mutable_push_interval_s()->set_min(0.1);
  c.mutable_randomization()->mutable_push_interval_s()->set_max(0.2);
  c.mutable_randomization()->set_enabled(randomization);
  const long at_start = g_allocations.load();
  VectorEnv env(c, robot, testing::StandAndSway(*robot, 2.0));
  // The counting hook is live: building an env allocates.
  ASSERT_GT(g_allocations.load(), at_start);
  env.Reset();
  std::vector<float> actions(4 * 29, 0.3f);
  for (int t = 0; t < 10; ++t) env.Step(actions.data());  // warm-up
  int ended = 0;
  const long before = g_allocations.load();
  for (int t = 0; t < 150; ++t) {
    env.Step(actions.data());
    for (int i = 0; i < 4; ++i) ended += env.terminated()[i] + env.truncated()[i];
  }
  const long after = g_allocations.load();
  EXPECT_GT(ended, 0) << "the stretch should include resets";
  EXPECT_EQ(after - before, 0) << "allocations during 150 vector steps, randomization " << randomization;
}

TEST(VectorEnv, StepDoesNotAllocateWithRandomization) { ExpectStepsDoNotAllocate(true); }
TEST(VectorEnv, StepDoesNotAllocateWithoutRandomization) { ExpectStepsDoNotAllocate(false); }

}  // namespace
}  // namespace heft

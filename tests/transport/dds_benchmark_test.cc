// The benchmark loops run and count what was received (no timing asserts:
// the numbers are for `heft bench cluster`).
#include "heft/transport/dds_benchmark.h"

#include <gtest/gtest.h>

#include "heft/transport/dds_bus.h"
#include "heft/transport/memory_bus.h"
#include "heft/transport/topics.h"
#include "tests/transport/dds_test_util.h"

namespace heft::transport {
namespace {

using testing::PinCycloneToLoopback;
using testing::UniqueTopic;

void ExpectConsistent(const ThroughputResult& r, size_t sample_bytes) {
  EXPECT_GT(r.samples, 0);
  EXPECT_GT(r.samples_per_second, 0);
  // Every counted sample carried exactly sample_bytes.
  EXPECT_NEAR(r.bytes_per_second, r.samples_per_second * static_cast<double>(sample_bytes), 1e-6 * r.bytes_per_second);
}

TEST(DdsBenchmark, RawLoopCountsReceivedSamples) {
  PinCycloneToLoopback();
  ExpectConsistent(RawDdsBlobLoop(testing::kDomainBenchRaw, 64 << 10, 0.3), 64 << 10);
}

TEST(DdsBenchmark, BusLoopCountsReceivedSamplesOnDdsAndInMemory) {
  PinCycloneToLoopback();
  auto writer_bus = MakeDdsBus(testing::kDomainBenchBus);
  auto reader_bus = MakeDdsBus(testing::kDomainBenchBus);
  ExpectConsistent(BusBlobLoop(*writer_bus, *reader_bus, UniqueTopic("bench_bus"), TrajectoryQos(), 64 << 10, 0.3),
                   64 << 10);
  auto memory = MakeMemoryBus();
  ExpectConsistent(BusBlobLoop(*memory, *memory, "bench_memory", TrajectoryQos(), 1000, 0.2), 1000);
}

}  // namespace
}  // namespace heft::transport

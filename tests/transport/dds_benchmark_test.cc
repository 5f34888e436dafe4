// The benchmark loops run and count what was received (no timing asserts:
// the numbers are for `heft bench cluster`).
#include "heft/transport/dds_benchmark.h"

#include <gtest/gtest.h>

#include <thread>

#include "heft/common/error.h"
#include "heft/transport/dds_bus.h"
#include "heft/transport/memory_bus.h"
#include "heft/transport/topics.h"
#include "tests/transport/dds_test_util.h"

namespace heft::transport {
namespace {

using testing::PinCycloneToLoopback;
using testing::UniqueTopic;

void ExpectConsistent(const ThroughputResult& r, size_t sample_bytes) {
  EXPECT_TRUE(r.complete);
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

// The split sides on two threads, as `heft bench cluster` runs them in two
// processes: the reader takes every sample the writer had accepted, then the
// end marker, and both report a complete run.
template <typename Read, typename Write>
void ExpectSidesAgree(Read read, Write write, size_t sample_bytes) {
  ThroughputResult reader_result;
  std::thread reader([&] { reader_result = read(); });
  const ThroughputResult writer_result = write();
  reader.join();
  ExpectConsistent(reader_result, sample_bytes);
  ExpectConsistent(writer_result, sample_bytes);
  EXPECT_EQ(reader_result.samples, writer_result.samples);
}

TEST(DdsBenchmark, RawSidesOnTwoThreads) {
  PinCycloneToLoopback();
  const std::string topic = UniqueTopic("bench_raw_sides");
  constexpr size_t kBytes = 32 << 10;
  ExpectSidesAgree([&] { return RawDdsBlobReader(testing::kDomainBenchRaw, topic, 0.3, kBytes); },
                   [&] { return RawDdsBlobWriter(testing::kDomainBenchRaw, topic, kBytes, 0.3); }, kBytes);
}

TEST(DdsBenchmark, BusSidesOnTwoThreadsOnDdsAndInMemory) {
  PinCycloneToLoopback();
  constexpr size_t kBytes = 32 << 10;
  auto writer_bus = MakeDdsBus(testing::kDomainBenchBus);
  auto reader_bus = MakeDdsBus(testing::kDomainBenchBus);
  const std::string topic = UniqueTopic("bench_bus_sides");
  ExpectSidesAgree([&] { return BusBlobReader(*reader_bus, topic, TrajectoryQos(), 0.3, kBytes); },
                   [&] { return BusBlobWriter(*writer_bus, topic, TrajectoryQos(), kBytes, 0.3); }, kBytes);
  auto memory = MakeMemoryBus();
  ExpectSidesAgree([&] { return BusBlobReader(*memory, "bench_memory_sides", TrajectoryQos(), 0.2, 1000); },
                   [&] { return BusBlobWriter(*memory, "bench_memory_sides", TrajectoryQos(), 1000, 0.2); }, 1000);
}

TEST(DdsBenchmark, ReaderRejectsSamplesOfTheWrongSize) {
  auto memory = MakeMemoryBus();
  ThroughputResult writer_result;
  std::thread writer([&] { writer_result = BusBlobWriter(*memory, "bench_wrong_size", TrajectoryQos(), 100, 0.2); });
  EXPECT_THROW(BusBlobReader(*memory, "bench_wrong_size", TrajectoryQos(), 0.2, 200), Error);
  writer.join();
  // Its reader left (by the exception): the writer stops early, incomplete.
  EXPECT_FALSE(writer_result.complete);
}

TEST(DdsBenchmark, WriterRefusesAnEmptySample) {
  auto memory = MakeMemoryBus();
  EXPECT_THROW(BusBlobWriter(*memory, "bench_empty", TrajectoryQos(), 0, 0.1), Error);
}

}  // namespace
}  // namespace heft::transport

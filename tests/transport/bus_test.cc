// The semantics of bus.h, checked on both implementations: the in-memory bus
// and the DDS bus (two participants in this process, pinned to loopback).
// Cyclone delivers to readers of the same process inside dds_write, so once
// a writer and reader are matched these tests need no settling sleeps; the
// network path is covered by dds_process_test.cc.
#include "heft/transport/bus.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "heft/transport/dds_bus.h"
#include "heft/transport/memory_bus.h"
#include "tests/transport/dds_test_util.h"

namespace heft::transport {
namespace {

using Clock = std::chrono::steady_clock;
using testing::PinCycloneToLoopback;
using testing::UniqueTopic;
using testing::WaitFor;

// A writer-side and a reader-side Bus.
struct MemoryBuses {
  explicit MemoryBuses(int /*domain*/) : writer_side(MakeMemoryBus()), reader_side(writer_side) {}
  std::shared_ptr<Bus> writer_side, reader_side;
};

struct DdsBuses {
  explicit DdsBuses(int domain) {
    PinCycloneToLoopback();
    writer_side = MakeDdsBus(domain);
    reader_side = MakeDdsBus(domain);
  }
  std::shared_ptr<Bus> writer_side, reader_side;
};

template <typename Buses>
class BusSemantics : public ::testing::Test {
 protected:
  void Open(int domain) { buses_ = std::make_unique<Buses>(domain); }
  Bus& writer_bus() { return *buses_->writer_side; }
  Bus& reader_bus() { return *buses_->reader_side; }

  // Discovery is asynchronous on DDS (and immediate in memory).
  static bool Matched(const Writer& w, const Reader& r) {
    return WaitFor([&] { return w.matched_readers() > 0 && r.matched_writers() > 0; }, 5.0);
  }
  // Takes until nothing arrives for `quiet_s`.
  static std::vector<Sample> Drain(Reader& r, double quiet_s) {
    std::vector<Sample> out;
    Sample s;
    while (r.Take(&s, quiet_s)) out.push_back(s);
    return out;
  }

  std::unique_ptr<Buses> buses_;
};

using BusKinds = ::testing::Types<MemoryBuses, DdsBuses>;
class BusKindNames {
 public:
  template <typename T>
  static std::string GetName(int) {
    return std::is_same_v<T, MemoryBuses> ? "Memory" : "Dds";
  }
};
TYPED_TEST_SUITE(BusSemantics, BusKinds, BusKindNames);

TopicQos KeepAll(int queue, double blocking_s) {
  TopicQos q;
  q.history_depth = 0;
  q.max_queued_samples = queue;
  q.max_blocking_s = blocking_s;
  return q;
}

TYPED_TEST(BusSemantics, ReliableKeepAllDeliversEverySampleInWriteOrderPerKey) {
  this->Open(testing::kDomainOrder);
  const std::string topic = UniqueTopic("order");
  const TopicQos qos = KeepAll(32, 2.0);
  auto reader = this->reader_bus().CreateReader(topic, qos);
  auto writer = this->writer_bus().CreateWriter(topic, qos);
  ASSERT_TRUE(this->Matched(*writer, *reader));

  // 2000 samples over 3 keys, written faster than taken: the queue of 32
  // fills and Write blocks, and still nothing is lost.
  constexpr int kCount = 2000;
  std::atomic<int> refused{0};
  std::thread producer([&] {
    for (int i = 0; i < kCount; ++i) {
      if (!writer->Write("k" + std::to_string(i % 3), std::to_string(i))) refused++;
    }
  });
  std::map<std::string, std::vector<int>> got;
  int taken = 0;
  Sample s;
  while (taken < kCount && reader->Take(&s, 3.0)) {
    got[s.key].push_back(std::stoi(s.payload));
    ++taken;
  }
  producer.join();
  EXPECT_EQ(refused.load(), 0);
  ASSERT_EQ(taken, kCount);
  for (int k = 0; k < 3; ++k) {
    const auto& values = got["k" + std::to_string(k)];
    ASSERT_EQ(values.size(), static_cast<size_t>(kCount / 3 + (k < kCount % 3 ? 1 : 0))) << "key k" << k;
    for (size_t j = 0; j < values.size(); ++j) ASSERT_EQ(values[j], static_cast<int>(3 * j) + k) << "key k" << k;
  }
  EXPECT_FALSE(reader->Take(&s, 0.0));
}

TYPED_TEST(BusSemantics, FullReaderQueueMakesWriteReturnFalseAfterMaxBlockingThenResumesWithoutLoss) {
  this->Open(testing::kDomainBackPressure);
  const std::string topic = UniqueTopic("back_pressure");
  const TopicQos qos = KeepAll(8, 0.3);
  auto reader = this->reader_bus().CreateReader(topic, qos);
  auto writer = this->writer_bus().CreateWriter(topic, qos);
  ASSERT_TRUE(this->Matched(*writer, *reader));

  // The reader takes nothing: after the queue (and whatever the writer may
  // hold unacknowledged) fills, a Write waits max_blocking_s and gives up.
  int accepted = 0;
  double refused_after_s = 0;
  for (int i = 0; i < 1000; ++i) {
    const auto t0 = Clock::now();
    if (!writer->Write("w", std::to_string(accepted))) {
      refused_after_s = std::chrono::duration<double>(Clock::now() - t0).count();
      break;
    }
    ++accepted;
  }
  ASSERT_GT(refused_after_s, 0.0) << "Write never reported back-pressure";
  EXPECT_GE(accepted, qos.max_queued_samples);
  EXPECT_GE(refused_after_s, 0.8 * qos.max_blocking_s);

  // Everything accepted is there, in order; the refused sample is not.
  std::vector<Sample> got = this->Drain(*reader, 0.5);
  ASSERT_EQ(static_cast<int>(got.size()), accepted);
  for (int i = 0; i < accepted; ++i) EXPECT_EQ(got[i].payload, std::to_string(i));

  // Room again: writes go through and arrive.
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(writer->Write("w", "again" + std::to_string(i)));
  got = this->Drain(*reader, 0.5);
  ASSERT_EQ(got.size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(got[i].payload, "again" + std::to_string(i));
}

TYPED_TEST(BusSemantics, KeepLastOneKeepsOnlyTheNewestSamplePerKey) {
  this->Open(testing::kDomainKeepLast);
  const std::string topic = UniqueTopic("keep_last");
  TopicQos qos;
  qos.history_depth = 1;
  auto reader = this->reader_bus().CreateReader(topic, qos);
  auto writer = this->writer_bus().CreateWriter(topic, qos);
  ASSERT_TRUE(this->Matched(*writer, *reader));

  for (int v = 0; v < 10; ++v) {
    for (const char* key : {"a", "b", "c"}) ASSERT_TRUE(writer->Write(key, std::to_string(v)));
  }
  std::map<std::string, std::vector<std::string>> got;
  for (const auto& s : this->Drain(*reader, 0.3)) got[s.key].push_back(s.payload);
  const std::vector<std::string> newest = {"9"};
  EXPECT_EQ(got.size(), 3u);
  EXPECT_EQ(got["a"], newest);
  EXPECT_EQ(got["b"], newest);
  EXPECT_EQ(got["c"], newest);
}

// The labeler farm's grant and revocation topics: reliable keep-last per
// key, so a reader that does not take never holds up the writer.
TYPED_TEST(BusSemantics, ReliableKeepLastNeverBlocksOnAReaderThatDoesNotTake) {
  this->Open(testing::kDomainKeepLast);
  const std::string topic = UniqueTopic("keep_last_stalled");
  TopicQos qos;
  qos.history_depth = 4;
  // A write that waited for the reader would block this long; the bound on
  // all 2000 writes below is half of it, a margin for a loaded machine.
  qos.max_blocking_s = 10.0;
  auto reader = this->reader_bus().CreateReader(topic, qos);
  auto writer = this->writer_bus().CreateWriter(topic, qos);
  ASSERT_TRUE(this->Matched(*writer, *reader));

  const auto t0 = Clock::now();
  for (int v = 0; v < 1000; ++v) {
    for (const char* key : {"a", "b"}) ASSERT_TRUE(writer->Write(key, std::to_string(v))) << v;
  }
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), qos.max_blocking_s / 2);
  std::map<std::string, std::vector<std::string>> got;
  for (const auto& s : this->Drain(*reader, 0.3)) got[s.key].push_back(s.payload);
  const std::vector<std::string> newest = {"996", "997", "998", "999"};
  EXPECT_EQ(got["a"], newest);
  EXPECT_EQ(got["b"], newest);
}

TYPED_TEST(BusSemantics, TransientLocalLateJoinerReceivesTheLatestSamplePerKey) {
  this->Open(testing::kDomainLateJoiner);
  const std::string topic = UniqueTopic("late_joiner");
  TopicQos qos;
  qos.durability = Durability::kTransientLocal;
  qos.history_depth = 1;
  auto writer = this->writer_bus().CreateWriter(topic, qos);
  for (int v = 0; v < 5; ++v) {
    ASSERT_TRUE(writer->Write("ps", "version " + std::to_string(v)));
    ASSERT_TRUE(writer->Write("learner", "step " + std::to_string(v)));
  }

  // Created after every write: gets the writer's history once matched.
  auto reader = this->reader_bus().CreateReader(topic, qos);
  std::map<std::string, std::vector<std::string>> got;
  Sample s;
  for (int i = 0; i < 2 && reader->Take(&s, 5.0); ++i) got[s.key].push_back(s.payload);
  while (reader->Take(&s, 0.3)) got[s.key].push_back(s.payload);
  EXPECT_EQ(got["ps"], std::vector<std::string>{"version 4"});
  EXPECT_EQ(got["learner"], std::vector<std::string>{"step 4"});
  EXPECT_EQ(got.size(), 2u);
}

TYPED_TEST(BusSemantics, EightMegabyteSampleRoundTripsIntact) {
  this->Open(testing::kDomainLargeSample);
  const std::string topic = UniqueTopic("large");
  const TopicQos qos = KeepAll(4, 5.0);
  auto reader = this->reader_bus().CreateReader(topic, qos);
  auto writer = this->writer_bus().CreateWriter(topic, qos);
  ASSERT_TRUE(this->Matched(*writer, *reader));

  std::string payload(8 << 20, '\0');
  uint32_t x = 12345;  // xorshift: every byte position distinguishable
  for (auto& c : payload) {
    x ^= x << 13, x ^= x >> 17, x ^= x << 5;
    c = static_cast<char>(x);
  }
  ASSERT_TRUE(writer->Write("chunk-0", payload));
  ASSERT_TRUE(writer->Write("chunk-1", "small after large"));
  Sample s;
  ASSERT_TRUE(reader->Take(&s, 5.0));
  EXPECT_EQ(s.key, "chunk-0");
  ASSERT_EQ(s.payload.size(), payload.size());
  EXPECT_TRUE(s.payload == payload);
  ASSERT_TRUE(reader->Take(&s, 5.0));
  EXPECT_EQ(s.payload, "small after large");
}

// Keys of each length mod 4 (the padding before the payload length on DDS)
// and payloads that are empty, short or binary with NULs come back exactly.
TYPED_TEST(BusSemantics, KeysAndPayloadsOfEveryShapeRoundTrip) {
  this->Open(testing::kDomainShapes);
  const std::string topic = UniqueTopic("shapes");
  const TopicQos qos = KeepAll(64, 2.0);
  auto reader = this->reader_bus().CreateReader(topic, qos);
  auto writer = this->writer_bus().CreateWriter(topic, qos);
  ASSERT_TRUE(this->Matched(*writer, *reader));

  std::multiset<std::pair<std::string, std::string>> sent, got;
  const std::string binary("\0a\0\xff\x01", 5);
  const std::vector<std::string> payloads = {"", "x", "yz", binary, std::string(255, '\0')};
  for (int key_length = 0; key_length <= 4; ++key_length) {
    for (const std::string& payload : payloads) {
      const std::string key(key_length, static_cast<char>('a' + key_length));
      ASSERT_TRUE(writer->Write(key, payload));
      sent.emplace(key, payload);
    }
  }
  Sample s;
  while (got.size() < sent.size() && reader->Take(&s, 3.0)) got.emplace(s.key, s.payload);
  EXPECT_EQ(got, sent);
}

TYPED_TEST(BusSemantics, ReaderKeepsWorkingWhenItsWriterIsReplaced) {
  this->Open(testing::kDomainWriterReplaced);
  const std::string topic = UniqueTopic("writer_replaced");
  const TopicQos qos = KeepAll(16, 1.0);
  auto reader = this->reader_bus().CreateReader(topic, qos);
  Sample s;
  for (int generation = 0; generation < 3; ++generation) {
    auto writer = this->writer_bus().CreateWriter(topic, qos);
    ASSERT_TRUE(this->Matched(*writer, *reader)) << "generation " << generation;
    for (int i = 0; i < 10; ++i) ASSERT_TRUE(writer->Write("w", fmt::format("{}.{}", generation, i)));
    for (int i = 0; i < 10; ++i) {
      ASSERT_TRUE(reader->Take(&s, 3.0)) << "generation " << generation << " sample " << i;
      EXPECT_EQ(s.payload, fmt::format("{}.{}", generation, i));
    }
    writer.reset();
    // The writer's departure is an instance-state change, never a sample.
    ASSERT_TRUE(WaitFor([&] { return reader->matched_writers() == 0; }, 5.0));
    EXPECT_FALSE(reader->Take(&s, 0.05));
  }
}

TYPED_TEST(BusSemantics, MatchedCountsFollowReadersAndWritersComingAndGoing) {
  this->Open(testing::kDomainMatched);
  const std::string topic = UniqueTopic("matched");
  TopicQos qos;
  auto writer = this->writer_bus().CreateWriter(topic, qos);
  EXPECT_EQ(writer->matched_readers(), 0);
  auto r1 = this->reader_bus().CreateReader(topic, qos);
  auto r2 = this->reader_bus().CreateReader(topic, qos);
  EXPECT_TRUE(WaitFor([&] { return writer->matched_readers() == 2; }, 5.0)) << writer->matched_readers();
  EXPECT_TRUE(WaitFor([&] { return r1->matched_writers() == 1 && r2->matched_writers() == 1; }, 5.0));
  r2.reset();
  EXPECT_TRUE(WaitFor([&] { return writer->matched_readers() == 1; }, 5.0)) << writer->matched_readers();
  writer.reset();
  EXPECT_TRUE(WaitFor([&] { return r1->matched_writers() == 0; }, 5.0));
  EXPECT_EQ(r1->topic(), topic);
}

}  // namespace
}  // namespace heft::transport

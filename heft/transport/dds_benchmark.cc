#include "heft/transport/dds_benchmark.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <exception>
#include <optional>
#include <thread>

#include "heft/common/error.h"
#include "heft/transport/dds_internal.h"
#include "heft/transport/topics.h"
#include "keyed_blob.h"

namespace heft::transport {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kMatchTimeoutS = 5.0;
constexpr double kDrainTimeoutS = 2.0;

Clock::duration Seconds(double seconds) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}
Clock::time_point After(double seconds) { return Clock::now() + Seconds(seconds); }
double SecondsSince(Clock::time_point t0, Clock::time_point t1) {
  return std::chrono::duration<double>(t1 - t0).count();
}

// The loop both benchmarks share. write_one() sends one sample and returns
// whether it was accepted; take_some(timeout_s, &samples, &bytes) adds what
// it took. The writer runs on this thread for `seconds`; a reader thread
// takes until it has everything that was accepted or the drain time is up.
template <typename WriteOne, typename TakeSome>
ThroughputResult TimedLoop(double seconds, WriteOne write_one, TakeSome take_some) {
  std::atomic<int64_t> written{0};
  std::atomic<bool> writer_done{false};
  int64_t received = 0, received_bytes = 0;
  Clock::time_point last_received;
  std::exception_ptr reader_error;
  std::atomic<bool> reader_failed{false};

  const auto t0 = Clock::now();
  std::thread reader([&] {
    try {
      std::optional<Clock::time_point> drain_deadline;
      for (;;) {
        const bool done = writer_done.load();
        if (done && received >= written.load()) break;
        if (done && !drain_deadline) drain_deadline = After(kDrainTimeoutS);
        if (drain_deadline && Clock::now() > *drain_deadline) break;
        const int64_t before = received;
        take_some(0.05, &received, &received_bytes);
        if (received > before) last_received = Clock::now();
      }
    } catch (...) {
      reader_error = std::current_exception();
      reader_failed.store(true);
    }
  });

  std::exception_ptr writer_error;
  try {
    const auto stop = t0 + Seconds(seconds);
    while (Clock::now() < stop && !reader_failed.load()) {
      if (write_one()) written.fetch_add(1);
    }
  } catch (...) {
    writer_error = std::current_exception();
  }
  writer_done.store(true);
  reader.join();
  if (writer_error) std::rethrow_exception(writer_error);
  if (reader_error) std::rethrow_exception(reader_error);

  ThroughputResult result;
  result.samples = received;
  const double elapsed = received > 0 ? SecondsSince(t0, last_received) : 0.0;
  if (elapsed > 0) {
    result.bytes_per_second = static_cast<double>(received_bytes) / elapsed;
    result.samples_per_second = static_cast<double>(received) / elapsed;
  }
  return result;
}

std::string Payload(size_t sample_bytes) {
  std::string payload(sample_bytes, '\0');
  for (size_t i = 0; i < sample_bytes; ++i) payload[i] = static_cast<char>(i * 131 + 7);
  return payload;
}

// Raw-API entities: children of the participants, deleted with them.
struct RawEndpoints {
  dds_entity_t writer = 0, reader = 0, waitset = 0;
};

}  // namespace

ThroughputResult RawDdsBlobLoop(int domain_id, size_t sample_bytes, double seconds) {
  using internal::CheckDds;
  // Per process: two benchmarks on one domain must not feed each other.
  const std::string topic = fmt::format("heft_bench_raw_blob_{}", ::getpid());
  internal::DdsParticipant writer_pp(domain_id, std::nullopt);
  internal::DdsParticipant reader_pp(domain_id, std::nullopt);

  // Reliable keep-all with TrajectoryQos()'s queue, spelled out in raw calls.
  const TopicQos like = TrajectoryQos();
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, static_cast<dds_duration_t>(like.max_blocking_s * 1e9));
  dds_qset_history(qos, DDS_HISTORY_KEEP_ALL, 0);
  dds_qset_resource_limits(qos, like.max_queued_samples, DDS_LENGTH_UNLIMITED, like.max_queued_samples);
  RawEndpoints e;
  try {
    const dds_entity_t wt = CheckDds(
        dds_create_topic(writer_pp.handle(), &heft_transport_idl_KeyedBlob_desc, topic.c_str(), nullptr, nullptr),
        "dds_create_topic", "benchmark topic", topic);
    const dds_entity_t rt = CheckDds(
        dds_create_topic(reader_pp.handle(), &heft_transport_idl_KeyedBlob_desc, topic.c_str(), nullptr, nullptr),
        "dds_create_topic", "benchmark topic", topic);
    e.writer = CheckDds(dds_create_writer(writer_pp.handle(), wt, qos, nullptr), "dds_create_writer", "benchmark topic",
                        topic);
    e.reader = CheckDds(dds_create_reader(reader_pp.handle(), rt, qos, nullptr), "dds_create_reader", "benchmark topic",
                        topic);
    const dds_entity_t cond = CheckDds(dds_create_readcondition(e.reader, DDS_ANY_STATE), "dds_create_readcondition",
                                       "benchmark topic", topic);
    e.waitset = CheckDds(dds_create_waitset(reader_pp.handle()), "dds_create_waitset", "benchmark topic", topic);
    CheckDds(dds_waitset_attach(e.waitset, cond, 0), "dds_waitset_attach", "benchmark topic", topic);
  } catch (...) {
    dds_delete_qos(qos);
    throw;
  }
  dds_delete_qos(qos);

  // Discovery is asynchronous even inside one process.
  const auto match_deadline = After(kMatchTimeoutS);
  for (;;) {
    dds_publication_matched_status_t st;
    CheckDds(dds_get_publication_matched_status(e.writer, &st), "dds_get_publication_matched_status", "benchmark topic",
             topic);
    if (st.current_count > 0) break;
    if (Clock::now() > match_deadline)
      ThrowError("DDS benchmark topic '{}': reader not matched in {} s", topic, kMatchTimeoutS);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }

  const std::string payload = Payload(sample_bytes);
  heft_transport_idl_KeyedBlob blob{};
  char key[] = "bench";
  blob.key = key;
  blob.payload._buffer = reinterpret_cast<uint8_t*>(const_cast<char*>(payload.data()));
  blob.payload._length = blob.payload._maximum = static_cast<uint32_t>(payload.size());
  blob.payload._release = false;

  auto write_one = [&] {
    const dds_return_t rc = dds_write(e.writer, &blob);
    if (rc == DDS_RETCODE_TIMEOUT) return false;
    CheckDds(rc, "dds_write", "benchmark topic", topic);
    return true;
  };
  auto take_some = [&](double timeout_s, int64_t* samples, int64_t* bytes) {
    CheckDds(dds_waitset_wait(e.waitset, nullptr, 0, static_cast<dds_duration_t>(timeout_s * 1e9)), "dds_waitset_wait",
             "benchmark topic", topic);
    constexpr int kBatch = 16;
    void* buffers[kBatch] = {};
    dds_sample_info_t infos[kBatch];
    const dds_return_t n =
        CheckDds(dds_take(e.reader, buffers, infos, kBatch, kBatch), "dds_take", "benchmark topic", topic);
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      ++*samples;
      *bytes += static_cast<const heft_transport_idl_KeyedBlob*>(buffers[i])->payload._length;
    }
    if (n > 0) dds_return_loan(e.reader, buffers, n);
  };
  return TimedLoop(seconds, write_one, take_some);
}

ThroughputResult BusBlobLoop(Bus& writer_bus, Bus& reader_bus, const std::string& topic, const TopicQos& qos,
                             size_t sample_bytes, double seconds) {
  auto reader = reader_bus.CreateReader(topic, qos);
  auto writer = writer_bus.CreateWriter(topic, qos);
  const auto match_deadline = After(kMatchTimeoutS);
  while (writer->matched_readers() == 0 || reader->matched_writers() == 0) {
    if (Clock::now() > match_deadline) {
      ThrowError("Bus benchmark topic '{}' on {}: reader not matched in {} s", topic, writer_bus.Describe(),
                 kMatchTimeoutS);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const std::string payload = Payload(sample_bytes);
  Sample sample;
  auto write_one = [&] { return writer->Write("bench", payload); };
  auto take_some = [&](double timeout_s, int64_t* samples, int64_t* bytes) {
    // Take one with a wait, then up to a batch of what is already there.
    double wait = timeout_s;
    for (int i = 0; i < 16 && reader->Take(&sample, wait); ++i) {
      ++*samples;
      *bytes += static_cast<int64_t>(sample.payload.size());
      wait = 0;
    }
  };
  return TimedLoop(seconds, write_one, take_some);
}

}  // namespace heft::transport

#include "heft/transport/dds_benchmark.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <exception>
#include <optional>
#include <string_view>
#include <thread>

#include "heft/common/error.h"
#include "heft/transport/dds_internal.h"
#include "heft/transport/topics.h"
#include "keyed_blob.h"

namespace heft::transport {
namespace {

using Clock = std::chrono::steady_clock;
// A peer process links libtorch and needs about a second before main; on a
// busy machine discovery takes longer still.
constexpr double kMatchTimeoutS = 10.0;
// The reader's wait for its first sample: the writer's match wait and more.
constexpr double kFirstSampleTimeoutS = 15.0;
// After `seconds` of writing: a last Write may block max_blocking_s (2 s),
// then the marker has to get through and the reader has to leave.
constexpr double kEndTimeoutS = 6.0;
constexpr char kKey[] = "bench";

Clock::duration Seconds(double seconds) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}
Clock::time_point After(double seconds) { return Clock::now() + Seconds(seconds); }
double SecondsSince(Clock::time_point t0, Clock::time_point t1) {
  return std::chrono::duration<double>(t1 - t0).count();
}

std::string Payload(size_t sample_bytes) {
  std::string payload(sample_bytes, '\0');
  for (size_t i = 0; i < sample_bytes; ++i) payload[i] = static_cast<char>(i * 131 + 7);
  return payload;
}

// The writer side both benchmarks share. matched() is the number of matched
// readers; write_one(payload) sends one sample and returns whether it was
// accepted (false: back-pressure outlasted the blocking time).
template <typename Matched, typename WriteOne>
ThroughputResult WriteSide(const std::string& what, size_t sample_bytes, double seconds, Matched matched,
                           WriteOne write_one) {
  if (sample_bytes == 0) ThrowError("{}: sample_bytes must be >= 1 (an empty sample is the end marker)", what);
  const auto match_deadline = After(kMatchTimeoutS);
  while (matched() == 0) {
    if (Clock::now() > match_deadline) ThrowError("{}: no reader matched in {} s", what, kMatchTimeoutS);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const std::string payload = Payload(sample_bytes);
  ThroughputResult result;
  // A reader that went away (crashed, gave up) would leave this loop writing
  // into nothing, unblocked, until `seconds` are over.
  bool reader_stayed = true;
  const auto t0 = Clock::now();
  const auto stop = t0 + Seconds(seconds);
  while (Clock::now() < stop) {
    if (matched() == 0) {
      reader_stayed = false;
      break;
    }
    if (write_one(std::string_view(payload))) ++result.samples;
  }
  const auto t1 = Clock::now();
  const auto end_deadline = After(kEndTimeoutS);
  bool marked = false;
  while (reader_stayed && !marked && Clock::now() < end_deadline) {
    if (matched() == 0) {
      reader_stayed = false;
      break;
    }
    marked = write_one(std::string_view());
  }
  // The reader leaves once it took the marker, which it can only do after
  // every data sample: then nothing is left unacknowledged here.
  bool reader_left = false;
  while (marked && !reader_left && Clock::now() < end_deadline) {
    reader_left = matched() == 0;
    if (!reader_left) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  result.complete = reader_stayed && marked && reader_left;
  const double elapsed = SecondsSince(t0, t1);
  if (elapsed > 0) {
    result.samples_per_second = static_cast<double>(result.samples) / elapsed;
    result.bytes_per_second = result.samples_per_second * static_cast<double>(sample_bytes);
  }
  return result;
}

// The reader side both benchmarks share. take_some(timeout_s, on_payload)
// waits up to timeout_s for data and calls on_payload(payload_bytes) for
// each valid sample it took. Stops at the end marker, on `cancel`, or on the
// timeouts in the header.
template <typename TakeSome>
ThroughputResult ReadSide(const std::string& what, double seconds, size_t expected_bytes,
                          const std::atomic<bool>* cancel, TakeSome take_some) {
  ThroughputResult result;
  std::optional<Clock::time_point> first;
  Clock::time_point last, end_deadline;
  int64_t bytes_after_first = 0;
  bool ended = false;
  auto on_payload = [&](size_t bytes) {
    if (ended) return;
    if (bytes == 0) {
      ended = true;
      return;
    }
    if (expected_bytes != 0 && bytes != expected_bytes) {
      ThrowError("{}: a sample of {} bytes, expected {} (another writer on the topic?)", what, bytes, expected_bytes);
    }
    last = Clock::now();
    if (!first) {
      first = last;
      end_deadline = last + Seconds(seconds + kEndTimeoutS);
    } else {
      bytes_after_first += static_cast<int64_t>(bytes);
    }
    ++result.samples;
  };
  const auto first_deadline = After(kFirstSampleTimeoutS);
  while (!ended) {
    if (cancel != nullptr && cancel->load()) break;
    const auto now = Clock::now();
    if (!first && now > first_deadline) ThrowError("{}: no sample in {} s", what, kFirstSampleTimeoutS);
    if (first && now > end_deadline) break;
    take_some(0.05, on_payload);
  }
  result.complete = ended;
  if (result.samples > 1) {
    const double elapsed = SecondsSince(*first, last);
    if (elapsed > 0) {
      result.bytes_per_second = static_cast<double>(bytes_after_first) / elapsed;
      result.samples_per_second = static_cast<double>(result.samples - 1) / elapsed;
    }
  }
  return result;
}

// Runs read(cancel) on a thread and write() here; returns the reader's
// result. A writer that fails cancels the reader (which would otherwise wait
// out its first-sample timeout); a reader that fails leaves, which stops the
// writer.
template <typename Read, typename Write>
ThroughputResult InProcess(Read read, Write write) {
  std::atomic<bool> cancel{false};
  ThroughputResult result;
  std::exception_ptr reader_error, writer_error;
  std::thread reader([&] {
    try {
      result = read(&cancel);
    } catch (...) {
      reader_error = std::current_exception();
    }
  });
  try {
    write();
  } catch (...) {
    writer_error = std::current_exception();
    cancel.store(true);
  }
  reader.join();
  // The reader's error first: a writer whose reader died fails for that reason.
  if (reader_error) std::rethrow_exception(reader_error);
  if (writer_error) std::rethrow_exception(writer_error);
  return result;
}

// One raw endpoint (writer, or reader with a waitset) on its own participant;
// the participant deletes its children with it.
class RawEndpoint {
 public:
  enum class Kind { kWriter, kReader };

  RawEndpoint(int domain_id, const std::string& topic, Kind kind)
      : participant_(domain_id, std::nullopt), topic_(topic) {
    using internal::CheckDds;
    // Reliable keep-all with TrajectoryQos()'s queue, spelled out in raw calls.
    const TopicQos like = TrajectoryQos();
    dds_qos_t* qos = dds_create_qos();
    dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, static_cast<dds_duration_t>(like.max_blocking_s * 1e9));
    dds_qset_history(qos, DDS_HISTORY_KEEP_ALL, 0);
    dds_qset_resource_limits(qos, like.max_queued_samples, DDS_LENGTH_UNLIMITED, like.max_queued_samples);
    try {
      const dds_entity_t t = CheckDds(dds_create_topic(participant_.handle(), &heft_transport_idl_KeyedBlob_desc,
                                                       topic.c_str(), nullptr, nullptr),
                                      "dds_create_topic", "benchmark topic", topic);
      if (kind == Kind::kWriter) {
        entity_ = CheckDds(dds_create_writer(participant_.handle(), t, qos, nullptr), "dds_create_writer",
                           "benchmark topic", topic);
      } else {
        entity_ = CheckDds(dds_create_reader(participant_.handle(), t, qos, nullptr), "dds_create_reader",
                           "benchmark topic", topic);
        const dds_entity_t cond = CheckDds(dds_create_readcondition(entity_, DDS_ANY_STATE),
                                           "dds_create_readcondition", "benchmark topic", topic);
        waitset_ = CheckDds(dds_create_waitset(participant_.handle()), "dds_create_waitset", "benchmark topic", topic);
        CheckDds(dds_waitset_attach(waitset_, cond, 0), "dds_waitset_attach", "benchmark topic", topic);
      }
    } catch (...) {
      dds_delete_qos(qos);
      throw;
    }
    dds_delete_qos(qos);
  }

  dds_entity_t entity() const { return entity_; }
  dds_entity_t waitset() const { return waitset_; }
  dds_return_t Check(dds_return_t rc, const char* call) const {
    return internal::CheckDds(rc, call, "benchmark topic", topic_);
  }

 private:
  internal::DdsParticipant participant_;
  std::string topic_;
  dds_entity_t entity_ = 0, waitset_ = 0;
};

ThroughputResult RawReader(int domain_id, const std::string& topic, double seconds, size_t expected_bytes,
                           const std::atomic<bool>* cancel) {
  RawEndpoint e(domain_id, topic, RawEndpoint::Kind::kReader);
  auto take_some = [&](double timeout_s, auto&& on_payload) {
    e.Check(dds_waitset_wait(e.waitset(), nullptr, 0, static_cast<dds_duration_t>(timeout_s * 1e9)),
            "dds_waitset_wait");
    constexpr int kBatch = 16;
    void* buffers[kBatch] = {};
    dds_sample_info_t infos[kBatch];
    const dds_return_t n = e.Check(dds_take(e.entity(), buffers, infos, kBatch, kBatch), "dds_take");
    // The sizes first and the loan back, so on_payload may throw.
    size_t sizes[kBatch];
    int valid = 0;
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      sizes[valid++] = static_cast<const heft_transport_idl_KeyedBlob*>(buffers[i])->payload._length;
    }
    if (n > 0) dds_return_loan(e.entity(), buffers, n);
    for (int i = 0; i < valid; ++i) on_payload(sizes[i]);
  };
  return ReadSide(fmt::format("raw DDS benchmark reader '{}' on domain {}", topic, domain_id), seconds, expected_bytes,
                  cancel, take_some);
}

ThroughputResult BusReader(Bus& bus, const std::string& topic, const TopicQos& qos, double seconds,
                           size_t expected_bytes, const std::atomic<bool>* cancel) {
  auto reader = bus.CreateReader(topic, qos);
  Sample sample;
  auto take_some = [&](double timeout_s, auto&& on_payload) {
    // Take one with a wait, then up to a batch of what is already there.
    double wait = timeout_s;
    for (int i = 0; i < 16 && reader->Take(&sample, wait); ++i) {
      on_payload(sample.payload.size());
      wait = 0;
    }
  };
  return ReadSide(fmt::format("Bus benchmark reader '{}' on {}", topic, bus.Describe()), seconds, expected_bytes,
                  cancel, take_some);
}

}  // namespace

ThroughputResult RawDdsBlobWriter(int domain_id, const std::string& topic, size_t sample_bytes, double seconds) {
  RawEndpoint e(domain_id, topic, RawEndpoint::Kind::kWriter);
  heft_transport_idl_KeyedBlob blob{};
  blob.key = const_cast<char*>(kKey);  // dds_write only reads it
  blob.payload._release = false;
  auto write_one = [&](std::string_view payload) {
    // dds_write serializes and never frees or modifies the sample.
    blob.payload._buffer = reinterpret_cast<uint8_t*>(const_cast<char*>(payload.data()));
    blob.payload._length = blob.payload._maximum = static_cast<uint32_t>(payload.size());
    const dds_return_t rc = dds_write(e.entity(), &blob);
    if (rc == DDS_RETCODE_TIMEOUT) return false;
    e.Check(rc, "dds_write");
    return true;
  };
  auto matched = [&] {
    dds_publication_matched_status_t st;
    e.Check(dds_get_publication_matched_status(e.entity(), &st), "dds_get_publication_matched_status");
    return st.current_count;
  };
  return WriteSide(fmt::format("raw DDS benchmark writer '{}' on domain {}", topic, domain_id), sample_bytes, seconds,
                   matched, write_one);
}

ThroughputResult RawDdsBlobReader(int domain_id, const std::string& topic, double seconds, size_t expected_bytes) {
  return RawReader(domain_id, topic, seconds, expected_bytes, nullptr);
}

ThroughputResult BusBlobWriter(Bus& bus, const std::string& topic, const TopicQos& qos, size_t sample_bytes,
                               double seconds) {
  auto writer = bus.CreateWriter(topic, qos);
  auto matched = [&] { return writer->matched_readers(); };
  auto write_one = [&](std::string_view payload) { return writer->Write(kKey, payload); };
  return WriteSide(fmt::format("Bus benchmark writer '{}' on {}", topic, bus.Describe()), sample_bytes, seconds,
                   matched, write_one);
}

ThroughputResult BusBlobReader(Bus& bus, const std::string& topic, const TopicQos& qos, double seconds,
                               size_t expected_bytes) {
  return BusReader(bus, topic, qos, seconds, expected_bytes, nullptr);
}

ThroughputResult RawDdsBlobLoop(int domain_id, size_t sample_bytes, double seconds) {
  // Per process: two benchmarks on one domain must not feed each other.
  const std::string topic = fmt::format("heft_bench_raw_blob_{}", ::getpid());
  return InProcess(
      [&](const std::atomic<bool>* cancel) { return RawReader(domain_id, topic, seconds, sample_bytes, cancel); },
      [&] { RawDdsBlobWriter(domain_id, topic, sample_bytes, seconds); });
}

ThroughputResult BusBlobLoop(Bus& writer_bus, Bus& reader_bus, const std::string& topic, const TopicQos& qos,
                             size_t sample_bytes, double seconds) {
  return InProcess(
      [&](const std::atomic<bool>* cancel) { return BusReader(reader_bus, topic, qos, seconds, sample_bytes, cancel); },
      [&] { BusBlobWriter(writer_bus, topic, qos, sample_bytes, seconds); });
}

}  // namespace heft::transport

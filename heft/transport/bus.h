// The messaging middleware seen by heft's services: named topics carrying
// keyed byte payloads (serialized protobuf messages), with a QoS per topic.
// Two implementations: Cyclone DDS (dds_bus.h, the real one) and an
// in-memory twin (memory_bus.h) with the same semantics for unit tests of
// the logic above it. Services only see this header.
//
// Semantics both implementations keep:
//  - reliable + keep-all: no sample is lost while writer and reader are
//    matched; Write() blocks while the reader's queue (max_queued_samples)
//    is full, up to max_blocking_s, then returns false (back-pressure: the
//    caller decides, nothing is dropped silently).
//  - keep-last(depth): per key, only the newest `depth` samples are kept.
//  - transient-local: a reader that joins late first receives what the
//    writer still holds (the latest `depth` per key).
//  - a writer or reader may come and go at any time (its peer keeps
//    working and reconnects when it comes back).
#pragma once

#include <memory>
#include <string>
#include <string_view>

namespace heft::transport {

enum class Reliability { kBestEffort, kReliable };
enum class Durability { kVolatile, kTransientLocal };

struct TopicQos {
  Reliability reliability = Reliability::kReliable;
  Durability durability = Durability::kVolatile;
  // 0 = keep all (bounded by max_queued_samples), else keep-last(depth) per key.
  int history_depth = 0;
  // Keep-all queue bound per reader: the back-pressure point. (On DDS the
  // writer may also hold ~500 kB unacknowledged; see dds_bus.h.)
  int max_queued_samples = 64;
  // How long Write() waits for room in a full keep-all queue.
  double max_blocking_s = 1.0;
};

struct Sample {
  std::string key;      // instance key (e.g. a worker id, a version)
  std::string payload;  // serialized protobuf message
};

class Writer {
 public:
  virtual ~Writer() = default;
  // Publishes one sample. Returns false if back-pressure outlasted
  // max_blocking_s (the sample was not sent). Throws heft::Error on a
  // middleware failure.
  virtual bool Write(std::string_view key, std::string_view payload) = 0;
  // Readers currently matched (discovered) on this topic.
  virtual int matched_readers() const = 0;
  virtual const std::string& topic() const = 0;
};

class Reader {
 public:
  virtual ~Reader() = default;
  // Takes the oldest available sample (on DDS: the oldest of some key; order
  // holds per key only), waiting up to timeout_s (0: do not wait). Returns
  // false if none arrived in time.
  virtual bool Take(Sample* sample, double timeout_s) = 0;
  virtual int matched_writers() const = 0;
  virtual const std::string& topic() const = 0;
};

class Bus {
 public:
  virtual ~Bus() = default;
  // Throws heft::Error naming the topic on a middleware failure.
  virtual std::unique_ptr<Writer> CreateWriter(const std::string& topic, const TopicQos& qos) = 0;
  virtual std::unique_ptr<Reader> CreateReader(const std::string& topic, const TopicQos& qos) = 0;
  // A short description ("dds domain 0", "memory").
  virtual std::string Describe() const = 0;
};

}  // namespace heft::transport

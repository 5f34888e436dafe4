// Blob throughput loops for `heft bench cluster`: the raw Cyclone C API
// against the same traffic through the heft Bus, so the command can report
// what the Bus layer costs. Both count only samples the reader actually took,
// over the time from the first write to the last sample taken.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "heft/transport/bus.h"

namespace heft::transport {

struct ThroughputResult {
  double bytes_per_second = 0;    // payload bytes received per second
  double samples_per_second = 0;  // samples received per second
  int64_t samples = 0;            // samples received
};

// A writer thread and a reader thread on two participants of DDS domain
// `domain_id` in this process, written against the Cyclone C API directly:
// keyed_blob.idl, one key, reliable keep-all with the queue of
// TrajectoryQos() (16 samples, 2 s blocking), loaned takes. Writes for
// `seconds`, then waits (at most 2 s more) for the reader to drain.
// Cyclone is configured from $CYCLONEDDS_URI, which must be set (e.g. by
// EnsureDdsConfig); if a heft Bus on this domain exists in the process, its
// configuration is used. Note that Cyclone delivers between participants of
// one process without the network, so this measures serialization, the
// history caches and the take path, not the UDP stack.
// Throws heft::Error on a Cyclone failure or if the reader is not matched
// within 5 s.
ThroughputResult RawDdsBlobLoop(int domain_id, size_t sample_bytes, double seconds);

// The same loop through the Bus interface: a writer on `writer_bus` and a
// reader on `reader_bus` (the same Bus or two, DDS or memory) on `topic`
// with `qos`. Writes that report back-pressure (false) are not counted and
// retried. Throws heft::Error if the reader is not matched within 5 s.
ThroughputResult BusBlobLoop(Bus& writer_bus, Bus& reader_bus, const std::string& topic, const TopicQos& qos,
                             size_t sample_bytes, double seconds);

}  // namespace heft::transport

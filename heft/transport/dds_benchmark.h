// Blob throughput loops for `heft bench cluster`: the raw Cyclone C API
// against the same traffic through the heft Bus, so the command can report
// what the Bus layer costs.
//
// Each loop has a writer side and a reader side that may run in different
// processes (the path services use: UDP over lo, fragmentation, acks) or on
// two threads of one process (where Cyclone hands samples over without the
// network). They meet on a topic of a DDS domain:
//  - the writer waits until a reader is matched, writes `sample_bytes`
//    samples (one key, "bench") for `seconds`, then writes an end marker: a
//    sample with an empty payload on the same key, so DDS delivers it after
//    every data sample (order holds per key). It then waits (bounded) for
//    the reader to leave, which the reader does once it took the marker, so
//    no data is still unacknowledged when the writer goes.
//  - the reader counts only samples it actually took, and times them from
//    its first sample to its last data sample: the steady rate, without
//    discovery or the writer's start.
// Nothing waits forever: the writer gives up if no reader matches in 10 s
// and stops early if its reader leaves; the reader gives up if no sample
// arrives in 15 s and stops `seconds` + 6 s after its first sample if the
// marker never comes (complete = false).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "heft/transport/bus.h"

namespace heft::transport {

struct ThroughputResult {
  // Reader: received over [first sample, last sample], counting the samples
  // after the first (the first opens the interval). Writer: accepted over
  // its write time.
  double bytes_per_second = 0;    // payload bytes per second
  double samples_per_second = 0;  // samples per second
  int64_t samples = 0;            // data samples taken (reader) or accepted (writer), all of them
  // Reader: it took the writer's end marker. Writer: its reader stayed
  // matched until the end and left after the marker. False: it stopped on a
  // timeout or because the peer went away.
  bool complete = false;
};

// The raw sides, written against the Cyclone C API directly: one participant
// each on DDS domain `domain_id`, keyed_blob.idl on `topic`, reliable
// keep-all with the queue of TrajectoryQos() (2 samples, 2 s blocking),
// loaned batch takes. Cyclone is configured from $CYCLONEDDS_URI, which must
// be set (e.g. by EnsureDdsConfig); if a heft Bus on this domain exists in
// the process, its configuration is used. `sample_bytes` must be >= 1 (an
// empty payload is the end marker). The reader throws heft::Error if a data
// sample is not `expected_bytes` long (0: any length). Both throw
// heft::Error on a Cyclone failure or a start timeout (above).
ThroughputResult RawDdsBlobWriter(int domain_id, const std::string& topic, size_t sample_bytes, double seconds);
ThroughputResult RawDdsBlobReader(int domain_id, const std::string& topic, double seconds, size_t expected_bytes = 0);

// The same sides through the Bus interface, on `topic` with `qos` (the
// caller passes TrajectoryQos() to compare with the raw loop). Writes that
// report back-pressure (false) are not counted and retried.
ThroughputResult BusBlobWriter(Bus& bus, const std::string& topic, const TopicQos& qos, size_t sample_bytes,
                               double seconds);
ThroughputResult BusBlobReader(Bus& bus, const std::string& topic, const TopicQos& qos, double seconds,
                               size_t expected_bytes = 0);

// Both raw sides in this process (the reader on a thread), on a topic
// private to this process: the reader's result. Note that Cyclone delivers
// between participants of one process without the network, so this measures
// serialization, the history caches and the take path, not the UDP stack.
ThroughputResult RawDdsBlobLoop(int domain_id, size_t sample_bytes, double seconds);

// Both Bus sides in this process: a writer on `writer_bus` and a reader (on
// a thread) on `reader_bus`, the same Bus or two, DDS or memory. The
// reader's result.
ThroughputResult BusBlobLoop(Bus& writer_bus, Bus& reader_bus, const std::string& topic, const TopicQos& qos,
                             size_t sample_bytes, double seconds);

}  // namespace heft::transport

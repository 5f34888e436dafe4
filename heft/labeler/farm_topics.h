// The labeler farm's DDS topics (heft/transport/bus.h), protobuf bytes as
// the cluster's (proto/heft/labeler.proto). All reliable: a lost lease
// request or result only costs a retry or an expired lease, but a lost
// control reply would leave the CLI waiting. The coordinator's grants and
// revocations (FarmWorkerQos) are keep-last per worker instead, so that a
// stalled worker (SIGSTOPped, swapping) never blocks the coordinator's
// writes to everyone else.
#pragma once

#include "heft/transport/bus.h"

namespace heft::labeler {

// CLI -> coordinator and back (the reply keyed by the CLI's requester id).
inline constexpr const char* kControlTopic = "heft_labeler_control";
inline constexpr const char* kControlReplyTopic = "heft_labeler_reply";
// Workers -> coordinator: "give me a task", "still working", results.
inline constexpr const char* kLeaseRequestTopic = "heft_labeler_lease_request";
inline constexpr const char* kLeaseRenewalTopic = "heft_labeler_lease_renewal";
inline constexpr const char* kResultTopic = "heft_labeler_result";
// Coordinator -> worker (keyed by worker id): grants, and revocations of
// leases the worker must stop working on.
inline constexpr const char* kLeaseGrantTopic = "heft_labeler_lease";
inline constexpr const char* kLeaseRevocationTopic = "heft_labeler_revoke";

// Keep-all with room: readers are drained every poll, and a full reader
// would stall the process's whole domain (heft/transport/dds_bus.h).
inline transport::TopicQos FarmQos() {
  transport::TopicQos q;
  q.reliability = transport::Reliability::kReliable;
  q.durability = transport::Durability::kVolatile;
  q.history_depth = 0;
  q.max_queued_samples = 256;
  q.max_blocking_s = 2.0;
  return q;
}

// kLeaseGrantTopic and kLeaseRevocationTopic: reliable keep-last(4) per key
// (the worker id). A reader that neither takes nor acknowledges (a
// SIGSTOPped worker) costs the writer at most 4 samples per worker of
// unacknowledged data, so Write does not block (tests/transport: a stopped
// remote keep-last reader) while 4 x workers x a grant's size (~1 kB) stays
// under Cyclone's WhcHigh (<= 500 kB), i.e. for farms of ~100 workers. 4
// covers what a live worker can have outstanding (one request, a late
// grant, revocations). A lost grant's tasks expire back to the queue; a
// lost revocation is repeated at the worker's next renewal.
inline transport::TopicQos FarmWorkerQos() {
  transport::TopicQos q;
  q.reliability = transport::Reliability::kReliable;
  q.durability = transport::Durability::kVolatile;
  q.history_depth = 4;
  q.max_blocking_s = 2.0;
  return q;
}

}  // namespace heft::labeler

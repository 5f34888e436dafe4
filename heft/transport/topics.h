// heft's topics and the QoS chosen for each. Every topic carries a keyed
// octet sequence holding one serialized protobuf message (proto/heft/
// cluster.proto). Why protobuf bytes rather than typed IDL, per topic:
//  - trajectory: a chunk is ~10^6 floats in a dozen arrays whose sizes depend
//    on the config; as octets it is one memcpy each way, and the schema
//    (with its layout fingerprint for validation) evolves with the proto.
//  - param_announce / param_request / param_blob / param_upload: the blob is
//    a checkpoint file's bytes, already self-describing and CRC-checked;
//    typed IDL would add nothing but a second schema.
//  - status: small and typed IDL would let generic DDS tools show it, but
//    one schema language (protobuf, shared with configs and files) for all
//    topics keeps the adapter generic and the services free of IDL code.
#pragma once

#include "heft/transport/bus.h"

namespace heft::transport {

// Worker -> learner trajectory chunks. Reliable keep-all with a small queue:
// no silent loss, and a slow learner pushes back on workers (Write blocks).
inline constexpr const char* kTrajectoryTopic = "heft_trajectory";
inline TopicQos TrajectoryQos() {
  TopicQos q;
  q.reliability = Reliability::kReliable;
  q.durability = Durability::kVolatile;
  q.history_depth = 0;
  // A G1 chunk of 32 envs x 32 steps is ~10 MB. The learner drains this
  // queue into its own (one batch); anything queued beyond that would only
  // grow the policy lag, so workers are pushed back early instead.
  q.max_queued_samples = 2;
  q.max_blocking_s = 2.0;
  return q;
}

// param_server -> everyone: the latest stored version. Transient-local
// keep-last-1, so a worker or learner that starts late gets it at once.
inline constexpr const char* kParamAnnounceTopic = "heft_param_announce";
inline TopicQos ParamAnnounceQos() {
  TopicQos q;
  q.reliability = Reliability::kReliable;
  q.durability = Durability::kTransientLocal;
  q.history_depth = 1;
  return q;
}

// Anyone -> param_server: "send me version V". Reliable, volatile.
inline constexpr const char* kParamRequestTopic = "heft_param_request";
// param_server -> requester: a stored version in chunks. Reliable keep-all.
// Every reader of the topic receives every chunk, whoever asked: a process
// that is not fetching must still take and drop them, because on DDS a full
// keep-all reader stalls everything its process receives (dds_bus.h).
inline constexpr const char* kParamBlobTopic = "heft_param_blob";
// Learner -> param_server: a new version in chunks. Reliable keep-all.
inline constexpr const char* kParamUploadTopic = "heft_param_upload";
inline TopicQos ParamTransferQos() {
  TopicQos q;
  q.reliability = Reliability::kReliable;
  q.durability = Durability::kVolatile;
  q.history_depth = 0;
  q.max_queued_samples = 64;
  q.max_blocking_s = 2.0;
  return q;
}

// Every service -> `heft cluster status` and peers: heartbeats, keyed by
// service id. Transient-local keep-last-1 per key, so a status query sees
// each service's latest beat immediately.
inline constexpr const char* kStatusTopic = "heft_status";
inline TopicQos StatusQos() {
  TopicQos q;
  q.reliability = Reliability::kReliable;
  q.durability = Durability::kTransientLocal;
  q.history_depth = 1;
  return q;
}

}  // namespace heft::transport

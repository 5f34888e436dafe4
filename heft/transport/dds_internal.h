// Cyclone helpers shared by dds_bus.cc, dds_benchmark.cc and unitree_dds.cc.
// Private to heft/transport: includes dds/dds.h, so no public header may
// include it.
#pragma once

#include <dds/dds.h>

#include <optional>
#include <string>

#include "heft/transport/bus.h"

namespace heft::transport::internal {

// One DDS participant on `domain_id`, holding the domain for as long as it
// lives. Cyclone runs one instance per domain id per process: the first
// participant of a domain creates it from `config` (XML text; nullopt: from
// $CYCLONEDDS_URI, which must then be set), later ones join it. The domain is
// deleted with its last participant. Thread-safe.
class DdsParticipant {
 public:
  DdsParticipant(int domain_id, const std::optional<std::string>& config);
  ~DdsParticipant();
  DdsParticipant(const DdsParticipant&) = delete;
  DdsParticipant& operator=(const DdsParticipant&) = delete;

  dds_entity_t handle() const { return handle_; }
  int domain_id() const { return domain_id_; }

 private:
  int domain_id_;
  dds_entity_t handle_ = 0;
};

// The DDS QoS for `qos` (see dds_bus.h for the mapping). Caller owns the
// result (dds_delete_qos).
dds_qos_t* MakeDdsQos(const TopicQos& qos);

// Throws heft::Error "DDS <what> '<topic>': <call> failed: <retcode>" if
// `rc` is negative; returns it otherwise.
dds_return_t CheckDds(dds_return_t rc, const char* call, const std::string& what, const std::string& topic);

}  // namespace heft::transport::internal

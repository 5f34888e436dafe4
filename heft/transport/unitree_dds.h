// A Unitree humanoid's low-level DDS interface: rt/lowcmd (unitree_hg
// LowCmd_) and rt/lowstate (LowState_), with the IDL types of
// unitree_hg.idl, so a real G1 and Unitree SDK2 programs match them. This
// header is Cyclone-free; Cyclone stays in unitree_dds.cc.
//
// Two roles: the controller side (heft's g1_bridge) writes LowCmd_ and reads
// LowState_; the robot side (`heft robot sim --interface unitree`) does the
// opposite. QoS: writers RELIABLE, readers BEST_EFFORT, both KEEP_LAST (a
// best-effort reader matches either kind of writer, and a reliable
// keep-last writer never blocks on a slow reader), volatile.
//
// Network: a Unitree robot's DDS runs on domain 0 over one named interface
// (the robot PC's wired link). The interface is required: nothing here picks
// one, because Cyclone's own choice is the machine's first external interface.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "heft/transport/unitree_messages.h"

namespace heft::unitree {

struct DdsOptions {
  int domain_id = 0;
  // Required ("lo" in tests, the robot link's interface on the robot PC).
  std::string interface_name;
  // Unicast discovery peers; with allow_multicast false these are the only
  // way peers meet (loopback tests: {"127.0.0.1"}).
  std::vector<std::string> peers;
  // Unitree robots discover over multicast on their interface.
  bool allow_multicast = false;
  std::string lowcmd_topic = kLowCmdTopic;
  std::string lowstate_topic = kLowStateTopic;
  // Samples each reader keeps between takes (the newest win).
  int reader_depth = 8;
  // No writer at all (a dry run): Write throws, and no remote reader is
  // ever matched with this side.
  bool read_only = false;
};

enum class LowLevelRole {
  kController,  // writes LowCmd_, reads LowState_
  kRobot,       // reads LowCmd_, writes LowState_
};

// Throws heft::Error naming the field if `options` cannot be used (no
// interface, a bad domain id or topic name, a non-positive depth).
void ValidateDdsOptions(const DdsOptions& options);

// Not thread-safe: one thread writes and takes (a second thread needs an
// endpoint of its own).
class LowLevelEndpoint {
 public:
  // Throws heft::Error (naming the interface, domain and topic) if the
  // options are invalid or Cyclone cannot create the entities.
  LowLevelEndpoint(const DdsOptions& options, LowLevelRole role);
  ~LowLevelEndpoint();
  LowLevelEndpoint(const LowLevelEndpoint&) = delete;
  LowLevelEndpoint& operator=(const LowLevelEndpoint&) = delete;

  LowLevelRole role() const { return role_; }
  const DdsOptions& options() const { return options_; }

  // Writes the message as it is (its crc is not recomputed). Throws
  // heft::Error if called on the wrong role or if Cyclone refuses.
  void Write(const LowCmd& cmd);
  void Write(const LowState& state);

  // Appends every sample received since the last take, oldest first, and
  // returns how many; with `source_ns`, also each sample's source timestamp
  // (the writer's CLOCK_REALTIME when it wrote, ns). Throws on the wrong role.
  size_t TakeCommands(std::vector<LowCmd>* out, std::vector<int64_t>* source_ns = nullptr);
  size_t TakeStates(std::vector<LowState>* out, std::vector<int64_t>* source_ns = nullptr);

  // Blocks until the reader holds data or `timeout_s` passes; true if data.
  bool WaitForData(double timeout_s);

  // Discovery: remote endpoints matched with this side's writer / reader.
  int matched_readers() const;
  int matched_writers() const;

 private:
  struct Impl;
  DdsOptions options_;
  LowLevelRole role_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace heft::unitree

// The G1 bridge's I/O loop: LCM on one side (robot_command_t from the
// gateway, robot_state_t to it), Unitree DDS on the other (LowCmd_ to
// rt/lowcmd, LowState_ from rt/lowstate). Each accepted command is sent at
// once; between commands the latest one (or damping, once stale) is re-sent
// at send_hz. Every rejected message is counted and logged (at most once a
// second per kind) and the loop serves on. A dry run creates no rt/lowcmd
// writer: it prints the LowCmd_ it would send once a second.
#pragma once

#include <atomic>
#include <string>

#include "heft/robot_io/g1_bridge.h"

namespace heft {

struct G1BridgeRunOptions {
  // Wall seconds to run; 0 = until `stop`.
  double duration_s = 0;
};

struct G1BridgeRunSummary {
  G1BridgeCounters counters;
  double wall_s = 0;
  int64_t lowcmd_written = 0;  // handed to DDS (none in a dry run)
  int64_t write_failures = 0;  // Cyclone refused a write (counted, logged, served on)
  int64_t state_publish_failures = 0;  // LCM refused a robot_state_t
  int64_t commands_undecodable = 0;    // bytes on the command channel that were no robot_command_t
  int64_t handler_errors = 0;          // LCM handlers that threw (the message dropped)
  int64_t dry_run_prints = 0;
  std::string Describe() const;
};

// Runs until `stop` or the duration. Throws heft::Error if LCM or DDS
// cannot be opened (naming the URL / interface).
G1BridgeRunSummary RunG1Bridge(G1Bridge& bridge, const G1BridgeRunOptions& options, const std::atomic<bool>& stop);

}  // namespace heft

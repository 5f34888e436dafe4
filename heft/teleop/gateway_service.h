// The teleop gateway over LCM: subscribes to VR frames, robot state and
// mode requests, ticks a TeleopGateway at its rate on a steady schedule,
// and publishes each tick's command (the gateway validated and sealed it;
// the send checks its CRC again) and the gateway status. An e-stop request is answered with a damping
// command at once, not at the next tick, and leaving the loop sends one
// last damping command. Timers run on the monotonic clock.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "heft/teleop/gateway.h"

namespace heft {

class LcmEndpoint;

struct GatewayRunOptions {
  // Wall seconds to run; 0 = until `stop`.
  double duration_s = 0;
  // Sim-to-sim convenience: request STANDBY once robot state arrives and
  // POLICY once the ramp is done and VR frames are fresh (as an operator
  // would), again after every fall back to STANDBY. Never leaves DAMPING.
  bool auto_engage = false;
  // Fault injection (tests): corrupt the CRC of every Nth command after it
  // is sealed; such commands must never be sent.
  int corrupt_crc_every = 0;
  // gateway_status_t publications per second (TeleopConfig.status_hz).
  double status_hz = 50.0;
  // The policy's weights are read into cache this long before each tick
  // (TeleopGateway::PrefetchPolicy), off the tick's deadline; 0 = never; at
  // most half a tick. Not in TeleopConfig: a tuning constant of the loop.
  double prefetch_lead_us = 2000;
};

struct GatewayRunSummary {
  int64_t ticks = 0;
  int64_t missed_ticks = 0;  // skipped because the loop fell a whole tick behind
  int64_t commands_published = 0;
  int64_t commands_refused_at_send = 0;
  int64_t emergency_commands = 0;
  // Tick start minus its scheduled time, and the gateway's compute per tick (us).
  double jitter_p50_us = 0, jitter_p99_us = 0, jitter_max_us = 0;
  double compute_p50_us = 0, compute_p99_us = 0, compute_max_us = 0;
  TeleopCounters counters;
  std::string final_mode;
  // key=value pairs on one line.
  std::string Describe() const;
};

// The q-quantile of `values` (nearest rank, rounding half up), 0 if empty.
double Quantile(std::vector<double> values, double q);

GatewayRunSummary RunGateway(TeleopGateway& gateway, LcmEndpoint& lcm, const GatewayRunOptions& options,
                             const std::atomic<bool>& stop);

}  // namespace heft

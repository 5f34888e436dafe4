#include "heft/teleop/gateway_service.h"

#include <algorithm>
#include <chrono>
#include <thread>
#include <vector>

#include "fmt/format.h"
#include "heft/common/logging.h"
#include "heft/common/monotonic_clock.h"
#include "heft/transport/lcm_channels.h"
#include "heft/transport/lcm_endpoint.h"
#include "heft/transport/lcm_messages.h"

namespace heft {
namespace {

using Clock = std::chrono::steady_clock;

}  // namespace

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i = static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

std::string GatewayRunSummary::Describe() const {
  return fmt::format(
      "ticks={} missed_ticks={} commands_published={} commands_refused_at_send={} emergency_commands={} mode={} vr_frames={} vr_rejected={} states={} "
      "state_rejected={} mode_requests={} mode_requests_rejected={} commands_refused={} stale_vr_events={} "
      "stale_state_events={} guard_trips={} policy_ticks={} held_reference_ticks={} reach_limited_ticks={} step_limited_ticks={} jitter_p50_us={:.0f} "
      "jitter_p99_us={:.0f} jitter_max_us={:.0f} compute_p50_us={:.0f} compute_p99_us={:.0f} compute_max_us={:.0f}",
      ticks, missed_ticks, commands_published, commands_refused_at_send, emergency_commands, final_mode, counters.vr_frames, counters.vr_rejected,
      counters.states, counters.state_rejected, counters.mode_requests, counters.mode_requests_rejected,
      counters.commands_refused, counters.stale_vr_events, counters.stale_state_events, counters.guard_trips,
      counters.policy_ticks, counters.held_reference_ticks, counters.reach_limited_ticks,
      counters.step_limited_ticks, jitter_p50_us, jitter_p99_us, jitter_max_us,
      compute_p50_us, compute_p99_us, compute_max_us);
}

GatewayRunSummary RunGateway(TeleopGateway& gateway, LcmEndpoint& lcm, const GatewayRunOptions& options,
                             const std::atomic<bool>& stop) {
  auto log = GetLogger("teleop");
  GatewayRunSummary summary;
  heft_lcm::robot_command_t command;
  // The gateway validated and sealed the command (CommandSendable in
  // FillCommand); a change since then breaks its CRC, so that is all the
  // send checks again.
  auto publish = [&](heft_lcm::robot_command_t& c) {
    if (const std::string why = CommandCrcMismatch(c); !why.empty()) {
      ++summary.commands_refused_at_send;
      log->error("not sent: {}", why);
      return false;
    }
    return lcm.Publish(lcm_channels::kRobotCommand, c);
  };
  lcm.Subscribe<heft_lcm::vr_frame_t>(lcm_channels::kVrFrame, [&](const std::string&, const heft_lcm::vr_frame_t& f) {
    gateway.OnVrFrame(f, MonotonicNowUs(), RealtimeNowUs());
  });
  lcm.Subscribe<heft_lcm::robot_state_t>(lcm_channels::kRobotState,
                                         [&](const std::string&, const heft_lcm::robot_state_t& s) {
                                           gateway.OnRobotState(s, MonotonicNowUs());
                                         });
  lcm.Subscribe<heft_lcm::mode_request_t>(
      lcm_channels::kModeRequest, [&](const std::string&, const heft_lcm::mode_request_t& r) {
        const int64_t now = MonotonicNowUs();
        if (gateway.OnModeRequest(r, now, RealtimeNowUs()) &&
            gateway.EmergencyCommand(now, &command, "e-stop", RealtimeNowUs())) {
          // Damping now, not at the next tick.
          if (publish(command)) ++summary.emergency_commands;
        }
      });

  const auto tick = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(gateway.tick_s()));
  const auto start = Clock::now();
  const auto end = options.duration_s > 0 ? start + std::chrono::duration_cast<Clock::duration>(
                                                        std::chrono::duration<double>(options.duration_s))
                                          : Clock::time_point::max();
  const int status_every =
      std::max(1, static_cast<int>(1.0 / gateway.tick_s() / std::max(options.status_hz, 1e-3) + 0.5));
  std::vector<double> jitter_us, compute_us;
  jitter_us.reserve(1 << 16);
  compute_us.reserve(1 << 16);
  auto next = start + tick;
  int64_t auto_seq = 1'000'000'000;  // auto-engage requests: their own seq range
  // The prefetch's lead, at most half a tick (a longer one would read the
  // weights right after the previous tick, while they are still in cache).
  const auto lead = std::min<Clock::duration>(
      tick / 2, std::chrono::duration_cast<Clock::duration>(
                    std::chrono::duration<double, std::micro>(std::max(0.0, options.prefetch_lead_us))));
  while (!stop.load() && Clock::now() < end) {
    // Handle messages until the tick is due, with the policy's weights
    // brought into cache `lead` before it.
    bool prefetched = options.prefetch_lead_us <= 0;
    for (auto now = Clock::now(); now < next; now = Clock::now()) {
      if (!prefetched && now >= next - lead) {
        gateway.PrefetchPolicy();
        prefetched = true;
        continue;
      }
      const auto until = prefetched ? next : next - lead;
      lcm.HandleFor(std::chrono::duration<double>(until - now).count());
    }
    // Bounded, so a message flood cannot starve the tick.
    for (int i = 0; i < 256 && lcm.HandleFor(0.0) > 0; ++i) {
    }
    const auto started = Clock::now();
    jitter_us.push_back(std::chrono::duration<double, std::micro>(started - next).count());
    const int64_t now_us = MonotonicNowUs(), wall_us = RealtimeNowUs();
    if (options.auto_engage) {
      const TeleopMode mode = gateway.mode();
      heft_lcm::mode_request_t r{};
      r.timestamp_us = wall_us;
      r.source = "auto-engage";
      r.estop = false;
      r.mode = -1;
      const auto& c = gateway.counters();
      if (mode == TeleopMode::kPassive && c.states > 0 && gateway.transitions().empty()) r.mode = 1;
      if (mode == TeleopMode::kStandby && c.vr_frames > 0 && summary.ticks % 25 == 0) r.mode = 2;
      if (r.mode >= 0) {
        r.seq = ++auto_seq;
        gateway.OnModeRequest(r, now_us, wall_us);
      }
    }
    if (gateway.Tick(now_us, &command, wall_us)) {
      if (options.corrupt_crc_every > 0 && (summary.ticks + 1) % options.corrupt_crc_every == 0) {
        command.crc ^= 0x1;  // fault injection: this one must not go out
      }
      if (publish(command)) ++summary.commands_published;
    }
    compute_us.push_back(gateway.last_tick_compute_s() * 1e6);
    if (summary.ticks % status_every == 0) lcm.Publish(lcm_channels::kGatewayStatus, gateway.Status(now_us));
    ++summary.ticks;
    next += tick;
    // Late by a whole tick or more: skip the missed ticks (never run them
    // back to back: the student's history is one frame per 20 ms).
    const auto now = Clock::now();
    if (now >= next) {
      const int64_t missed = 1 + (now - next) / tick;
      summary.missed_ticks += missed;
      next += missed * tick;
      if (summary.missed_ticks <= 10) log->warn("the tick loop fell behind: {} tick(s) skipped", missed);
    }
  }
  // Leaving: damping, not the last policy command held by the robot.
  if (gateway.EmergencyCommand(MonotonicNowUs(), &command, "the gateway is stopping", RealtimeNowUs()) &&
      publish(command)) {
    log->info("stopping: sent a damping command");
  }
  summary.jitter_p50_us = Quantile(jitter_us, 0.5);
  summary.jitter_p99_us = Quantile(jitter_us, 0.99);
  summary.jitter_max_us = jitter_us.empty() ? 0 : *std::max_element(jitter_us.begin(), jitter_us.end());
  summary.compute_p50_us = Quantile(compute_us, 0.5);
  summary.compute_p99_us = Quantile(compute_us, 0.99);
  summary.compute_max_us = compute_us.empty() ? 0 : *std::max_element(compute_us.begin(), compute_us.end());
  summary.counters = gateway.counters();
  summary.final_mode = TeleopModeName(gateway.mode());
  return summary;
}

}  // namespace heft

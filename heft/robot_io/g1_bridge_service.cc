#include "heft/robot_io/g1_bridge_service.h"

#include <poll.h>

#include <algorithm>
#include <map>
#include <utility>
#include <cstdio>
#include <vector>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/monotonic_clock.h"
#include "heft/common/rate_limited_log.h"
#include "heft/transport/lcm_channels.h"
#include "heft/transport/lcm_endpoint.h"
#include "heft/transport/unitree_dds.h"

namespace heft {
std::string G1BridgeRunSummary::Describe() const {
  return fmt::format(
      "{} lowcmd_written={} write_failures={} state_publish_failures={} commands_undecodable={} handler_errors={} "
      "wall_s={:.3f} dry_run_prints={}",
      counters.Describe(), lowcmd_written, write_failures, state_publish_failures, commands_undecodable,
      handler_errors, wall_s, dry_run_prints);
}

G1BridgeRunSummary RunG1Bridge(G1Bridge& bridge, const G1BridgeRunOptions& options, const std::atomic<bool>& stop) {
  auto log = GetLogger("g1_bridge");
  const config::G1BridgeConfig& c = bridge.config();
  unitree::DdsOptions dds;
  dds.domain_id = c.domain_id();
  dds.interface_name = c.interface();
  dds.peers.assign(c.peers().begin(), c.peers().end());
  dds.allow_multicast = c.allow_multicast();
  dds.lowcmd_topic = c.lowcmd_topic();
  dds.lowstate_topic = c.lowstate_topic();
  dds.read_only = c.dry_run();  // a dry run has no rt/lowcmd writer at all
  unitree::LowLevelEndpoint robot(dds, unitree::LowLevelRole::kController);
  LcmEndpoint lcm(c.lcm_url());
  log->info("DDS domain {} on {} ({} -> {}, {} <- {}), LCM {}; command time-out {:.0f} ms, send {:.0f} Hz{}",
            c.domain_id(), c.interface(), lcm_channels::kRobotCommand, c.lowcmd_topic(), lcm_channels::kRobotState,
            c.lowstate_topic(), lcm.url(), c.command_timeout_ms(), c.send_hz(),
            c.dry_run() ? "; DRY RUN: nothing is sent on " + c.lowcmd_topic() : "");

  G1BridgeRunSummary summary;
  // One rate limit per kind of rejection, so a flood of one kind never
  // hides another (the kind is the counter the rejection moved).
  std::map<const int64_t*, RateLimitedLog> rejection_logs;
  auto rejection_log = [&](const int64_t* kind) -> RateLimitedLog& {
    return rejection_logs.try_emplace(kind, "g1_bridge").first->second;
  };
  auto log_rejection = [&](const G1BridgeCounters& before, const std::string& why, int64_t now) {
    const G1BridgeCounters& after = bridge.counters();
    for (const auto& [b, a] : {std::pair{&before.commands_rejected_crc, &after.commands_rejected_crc},
                              std::pair{&before.commands_rejected_age, &after.commands_rejected_age},
                              std::pair{&before.commands_rejected_invalid, &after.commands_rejected_invalid},
                              std::pair{&before.commands_rejected_stale, &after.commands_rejected_stale},
                              std::pair{&before.states_rejected_crc, &after.states_rejected_crc},
                              std::pair{&before.states_rejected_invalid, &after.states_rejected_invalid},
                              std::pair{&before.states_rejected_tick, &after.states_rejected_tick},
                              std::pair{&before.states_rejected_motors, &after.states_rejected_motors}}) {
      if (*a != *b) {
        rejection_log(a).Log("dropped " + why, now);
        return;
      }
    }
    rejection_log(nullptr).Log("dropped " + why, now);
  };
  RateLimitedLog watchdog_log{"g1_bridge"}, state_damping_log{"g1_bridge"}, timeout_log{"g1_bridge"},
      write_log{"g1_bridge"}, publish_log{"g1_bridge"};
  const int64_t period_ns = static_cast<int64_t>(1e9 / c.send_hz());
  const int64_t start = MonotonicNowNs();
  const int64_t end = options.duration_s > 0 ? start + static_cast<int64_t>(options.duration_s * 1e9) : -1;
  int64_t next_send = start, next_print = start;
  int64_t watchdog_seen = 0, state_damping_seen = 0, timeouts_seen = 0;
  bool was_live = false;

  auto send = [&](int64_t now) {
    const std::optional<unitree::LowCmd> cmd = bridge.NextLowCmd(now);
    next_send = now + period_ns;
    if (!cmd) return;
    if (c.dry_run()) {
      if (now >= next_print) {
        std::printf("dry run, would send: %s", DescribeLowCmd(*cmd, static_cast<int>(kG1MotorNames.size())).c_str());
        std::fflush(stdout);
        ++summary.dry_run_prints;
        next_print = now + 1000000000;
      }
      return;
    }
    try {
      robot.Write(*cmd);
      ++summary.lowcmd_written;
    } catch (const Error& e) {
      ++summary.write_failures;
      write_log.Log(e.what(), now);
    }
  };

  // Commands are checked as they are handled; the newest accepted one is
  // sent once they are all handled (a burst after a stall sends one).
  bool accepted = false;
  lcm.Subscribe<heft_lcm::robot_command_t>(
      lcm_channels::kRobotCommand, [&](const std::string&, const heft_lcm::robot_command_t& cmd) {
        const int64_t now = MonotonicNowNs();
        const G1BridgeCounters before = bridge.counters();
        const std::string why = bridge.OnCommand(cmd, now, RealtimeNowUs());
        if (!why.empty()) {
          log_rejection(before, why, now);
          return;
        }
        accepted = true;
      });

  std::vector<unitree::LowState> states;
  heft_lcm::robot_state_t out;
  pollfd fd{lcm.fileno(), POLLIN, 0};
  for (;;) {
    int64_t now = MonotonicNowNs();
    if (stop.load() || (end > 0 && now >= end)) break;
    // Wait for LCM until the next send, in slices short enough that a
    // LowState_ waits at most half a millisecond for its forward.
    const int64_t wait_ns = std::clamp<int64_t>(next_send - now, 0, 500000);
    if (poll(&fd, 1, 0) == 0 && wait_ns > 0) {
      timespec ts{0, static_cast<long>(wait_ns)};
      ppoll(&fd, 1, &ts, nullptr);
    }
    accepted = false;
    lcm.HandleAvailable();
    // At once: the gateway's tick (and its e-stop) sets the pace, not ours.
    if (accepted) send(MonotonicNowNs());
    states.clear();
    robot.TakeStates(&states);
    now = MonotonicNowNs();
    for (const auto& s : states) {
      const G1BridgeCounters before = bridge.counters();
      const std::string why = bridge.OnLowState(s, now, RealtimeNowUs(), &out);
      if (!why.empty()) {
        log_rejection(before, why, now);
        continue;
      }
      if (!lcm.Publish(lcm_channels::kRobotState, out)) {
        ++summary.state_publish_failures;
        publish_log.Log(fmt::format("LCM refused robot_state_t tick {}", out.tick), now);
      }
    }
    bridge.CheckStateTimeout(now);
    if (now >= next_send) send(now);
    const bool live = bridge.command_live(now);
    if (live && !was_live) log->info("commands live: following the gateway's commands");
    was_live = live;
    if (bridge.counters().watchdog_events > watchdog_seen) {
      watchdog_seen = bridge.counters().watchdog_events;
      watchdog_log.Log(fmt::format("no valid command for {:.0f} ms: sending damping", c.command_timeout_ms()), now);
    }
    if (bridge.counters().state_damping_events > state_damping_seen) {
      state_damping_seen = bridge.counters().state_damping_events;
      state_damping_log.Log(fmt::format("no valid {} for {:.0f} ms: sending damping", c.lowstate_topic(),
                                        c.state_timeout_ms()),
                            now);
    }
    if (bridge.counters().state_timeouts > timeouts_seen) {
      timeouts_seen = bridge.counters().state_timeouts;
      timeout_log.Log(fmt::format("no valid {} for {:.0f} ms", c.lowstate_topic(), c.state_timeout_ms()), now);
    }
  }
  summary.counters = bridge.counters();
  summary.commands_undecodable = lcm.counters().decode_failures;
  summary.handler_errors = lcm.counters().handler_errors;
  summary.wall_s = (MonotonicNowNs() - start) * 1e-9;
  return summary;
}

}  // namespace heft

#include "apps/heft/bench_teleop_soak.h"

#include <signal.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "heft/cluster/process.h"
#include "heft/common/error.h"
#include "heft/common/monotonic_clock.h"
#include "heft/common/paths.h"
#include "heft/common/rng.h"
#include "heft/motion/builtin_clips.h"
#include "heft/sim/env_config.h"
#include "heft/teleop/gateway.h"
#include "heft/teleop/gateway_service.h"
#include "heft/teleop/vr_stream.h"
#include "heft/transport/lcm_channels.h"
#include "heft/transport/lcm_endpoint.h"

namespace heft::cli {
namespace {

using Clock = std::chrono::steady_clock;
using Mode = heft_lcm::gateway_status_t;

double Ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

// Commands injected on the robot's channel carry seqs from here, so the
// command checks below know them from the gateway's.
constexpr int64_t kIntruderSeq = 1'000'000'000'000;
// A late response: after its budget plus this (a loaded 2-core machine
// stalls a process for a few hundred ms now and then).
constexpr double kLateMarginMs = 250.0;

enum class Fault { kVrDropout, kStateDropout, kNanFrame, kBadCrc, kEStop, kOutOfOrder, kDampingLatch };
// The injected faults, taken in turn (their parameters drawn from the seed).
constexpr Fault kFaults[] = {Fault::kVrDropout, Fault::kStateDropout, Fault::kNanFrame,
                             Fault::kBadCrc,    Fault::kEStop,        Fault::kOutOfOrder};
// Every kind reported, the DAMPING latch included (probed at each recovery).
constexpr Fault kReported[] = {Fault::kVrDropout, Fault::kStateDropout, Fault::kNanFrame,  Fault::kBadCrc,
                               Fault::kEStop,     Fault::kOutOfOrder,   Fault::kDampingLatch};
const char* FaultName(Fault f) {
  switch (f) {
    case Fault::kVrDropout: return "vr_dropout";
    case Fault::kStateDropout: return "state_dropout";
    case Fault::kNanFrame: return "nan_frame";
    case Fault::kBadCrc: return "bad_crc_at_robot";
    case Fault::kEStop: return "estop";
    case Fault::kOutOfOrder: return "mode_out_of_order";
    case Fault::kDampingLatch: return "damping_latch";
  }
  return "?";
}

struct FaultStats {
  int injected = 0, ok = 0, late = 0, wrong = 0;
  int disturbed = 0;  // another fault (a stale state on a loaded machine) came in between: not judged
  double worst_ms = 0;  // the slowest response that came
  std::vector<std::string> wrong_examples;
};

// What the receiver thread has seen, under `mu`.
struct Observed {
  std::mutex mu;
  heft_lcm::gateway_status_t status{};
  bool have_status = false;
  Clock::time_point last_state{};
  bool have_state = false;
  // The sim's own stamps (CLOCK_REALTIME at publish): gaps in them are
  // the robot's, not this process's scheduling.
  int64_t last_state_stamp_us = 0;
  double worst_state_gap_ms = 0;  // since the last reset, from the stamps
  heft_lcm::robot_command_t last_command{};
  std::vector<Clock::time_point> damping_commands;  // since the last reset
  int64_t commands_checked = 0, violations = 0;
  std::vector<std::string> violation_examples;
};

}  // namespace

int TeleopSoak(const BenchTeleopOptions& o) {
  auto robot = RobotModel::Load(SourcePath("configs/robots/" + o.robot + ".textproto"));
  const config::EnvConfig env = LoadEnvConfig(SourcePath("configs/env/" + o.robot + "_tracking.textproto"));
  const auto layouts = BuildObsLayouts(env, robot->num_joints(), robot->num_keypoints());
  config::TeleopConfig tc;
  tc.set_robot(o.robot);
  const double tick_ms = 1000.0 / tc.tick_hz();
  const int nq = robot->num_joints();
  const Clip clip = MakeSquatSwayClip(*robot, 20.0, 0.1);
  const VrTrackerMap trackers = MakeVrTrackerMap(*robot, clip);
  std::printf("bench teleop soak: %s, %.1f min, seed %llu; the scripted reference follower at %.0f Hz against heft "
              "robot sim (band on); stale VR %.0f ms (hold %.1f s), stale state %.0f ms; late = budget + %.0f ms\n",
              o.robot.c_str(), o.soak_minutes, static_cast<unsigned long long>(o.seed), tc.tick_hz(),
              tc.stale_vr_ms(), tc.stale_vr_hold_s(), tc.stale_state_ms(), kLateMarginMs);
  std::fflush(stdout);

  const std::string sim_log = fmt::format("/tmp/heft_soak_sim_{}.log", getpid());
  auto sim = cluster::ChildProcess::Spawn(
      {cluster::ServiceBinary("heft"), "robot", "sim", "--robot", o.robot, "--gantry-s", "1000000"}, sim_log);

  Observed seen;
  LcmEndpoint gw_lcm, pub, sub;
  std::atomic<bool> stop{false};
  sub.Subscribe<heft_lcm::gateway_status_t>(lcm_channels::kGatewayStatus,
                                            [&](const std::string&, const heft_lcm::gateway_status_t& s) {
                                              std::lock_guard<std::mutex> lock(seen.mu);
                                              seen.status = s;
                                              seen.have_status = true;
                                            });
  sub.Subscribe<heft_lcm::robot_state_t>(lcm_channels::kRobotState,
                                         [&](const std::string&, const heft_lcm::robot_state_t& st) {
                                           const auto now = Clock::now();
                                           std::lock_guard<std::mutex> lock(seen.mu);
                                           if (seen.have_state) {
                                             seen.worst_state_gap_ms =
                                                 std::max(seen.worst_state_gap_ms,
                                                          (st.timestamp_us - seen.last_state_stamp_us) / 1000.0);
                                           }
                                           seen.last_state = now;
                                           seen.last_state_stamp_us = st.timestamp_us;
                                           seen.have_state = true;
                                         });
  auto violation = [&](const std::string& what) {
    ++seen.violations;
    if (seen.violation_examples.size() < 5) seen.violation_examples.push_back(what);
  };
  sub.Subscribe<heft_lcm::robot_command_t>(
      lcm_channels::kRobotCommand, [&](const std::string&, const heft_lcm::robot_command_t& c) {
        if (c.seq >= kIntruderSeq) return;
        const auto now = Clock::now();
        std::lock_guard<std::mutex> lock(seen.mu);
        ++seen.commands_checked;
        seen.last_command = c;
        if (!CommandCrcValid(c)) violation(fmt::format("command seq {}: bad CRC", c.seq));
        const std::string error = ValidateRobotCommand(c, nq);
        if (!error.empty()) violation(fmt::format("command seq {}: {}", c.seq, error));
        bool pd = false, damping = error.empty();
        for (int j = 0; j < nq && error.empty(); ++j) {
          pd |= c.kp[j] > 0;
          damping &= c.kp[j] == 0.0f && c.kd[j] > 0.0f;
          if (c.kp[j] > 0 && (c.q_des[j] < robot->joint_lower()[j] - 1e-5 || c.q_des[j] > robot->joint_upper()[j] + 1e-5)) {
            violation(fmt::format("command seq {}: q_des[{}] = {:.4f} outside the joint range", c.seq, j, c.q_des[j]));
          }
          if (c.tau_ff[j] != 0.0f) violation(fmt::format("command seq {}: tau_ff[{}] = {}", c.seq, j, c.tau_ff[j]));
        }
        // No PD command on a stale robot state: the command's stamp (the
        // gateway's CLOCK_REALTIME at its tick) against the newest state's
        // (the sim's, at publish). Messages reach this socket in order, so
        // every state the gateway had when it sent this has been seen. One
        // tick of slack: the gateway checks at its tick.
        const double state_age_ms =
            seen.have_state ? (c.timestamp_us - seen.last_state_stamp_us) / 1000.0 : 1e9;
        if (pd && state_age_ms > tc.stale_state_ms() + tick_ms) {
          violation(fmt::format("command seq {}: PD gains with the robot state {:.0f} ms old", c.seq, state_age_ms));
        }
        if (damping) seen.damping_commands.push_back(now);
      });
  TeleopGateway gateway(tc, robot, env, LoadTeleopPolicy("builtin:reference", *robot, layouts.student));
  GatewayRunOptions run;
  run.status_hz = tc.tick_hz();
  std::atomic<bool> gateway_stop{false};
  GatewayRunSummary summary;
  std::thread receiver([&] {
    while (!stop) sub.HandleFor(0.002);
  });
  std::thread gateway_thread([&] { summary = RunGateway(gateway, gw_lcm, run, gateway_stop); });
  // Joins both threads on every way out (a throw included).
  struct Joiner {
    std::atomic<bool>& a;
    std::atomic<bool>& b;
    std::thread& x;
    std::thread& y;
    ~Joiner() {
      a = true;
      b = true;
      if (x.joinable()) x.join();
      if (y.joinable()) y.join();
    }
  } joiner{gateway_stop, stop, gateway_thread, receiver};

  // The VR rig and the operator.
  Rng rng(o.seed, 17);
  int64_t vr_seq = 0, request_seq = 0, frame = 0, intruder_seq = kIntruderSeq;
  Clock::time_point vr_paused_until = Clock::now(), next_vr = Clock::now(), last_vr_sent = Clock::now();
  double vr_gap_ms = 0;  // the longest gap between frames sent, since the last reset
  bool nan_next = false;
  auto pump_vr = [&] {
    const auto now = Clock::now();
    if (now < vr_paused_until) {
      next_vr = vr_paused_until;  // resume at the pause's end, not a period later
      return;
    }
    if (now < next_vr) return;
    next_vr = now + std::chrono::milliseconds(20);
    vr_gap_ms = std::max(vr_gap_ms, Ms(last_vr_sent, now));
    last_vr_sent = now;
    auto f = ClipVrFrame(clip, trackers, static_cast<int>(frame++ % clip.num_frames), ++vr_seq, RealtimeNowUs());
    if (nan_next) {
      f.position[0][0] = std::numeric_limits<double>::quiet_NaN();
      nan_next = false;
    }
    pub.Publish(lcm_channels::kVrFrame, f);
  };
  // Runs the VR rig for `ms`, or until `done` holds; returns done().
  auto run_for = [&](double ms, const std::function<bool()>& done) {
    const auto end = Clock::now() + std::chrono::microseconds(static_cast<int64_t>(ms * 1000));
    while (Clock::now() < end) {
      if (done && done()) return true;
      pump_vr();
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return done ? done() : false;
  };
  auto status = [&] {
    std::lock_guard<std::mutex> lock(seen.mu);
    return seen.status;
  };
  auto request = [&](int8_t mode, bool estop, int64_t seq) {
    heft_lcm::mode_request_t r{};
    r.timestamp_us = RealtimeNowUs();
    r.seq = seq;
    r.mode = mode;
    r.estop = estop;
    r.source = "soak";
    pub.Publish(lcm_channels::kModeRequest, r);
  };
  auto mode_is = [&](int8_t m) { return [&, m] { return status().mode == m; }; };
  // Operator: from wherever the gateway is, back into POLICY.
  int engage_failures = 0, spontaneous_damping = 0;
  bool damping_expected = false;
  std::map<Fault, FaultStats> stats;
  std::function<void(Fault, bool, double, double, const std::string&)> record;
  auto engage = [&] {
    for (int attempt = 0; attempt < 3; ++attempt) {
      const int8_t m = status().mode;
      if (m == Mode::POLICY) return true;
      if (m == Mode::DAMPING) {
        if (!damping_expected) ++spontaneous_damping;
        damping_expected = false;
        // The latch: STANDBY is refused in DAMPING; only PASSIVE leaves it.
        const heft_lcm::gateway_status_t before = status();
        request(Mode::STANDBY, false, ++request_seq);
        run_for(200, nullptr);
        const heft_lcm::gateway_status_t after = status();
        const int64_t rejected = after.mode_requests_rejected - before.mode_requests_rejected;
        record(Fault::kDampingLatch, rejected == 1 && after.mode == Mode::DAMPING, -1, 0,
               fmt::format("STANDBY requested in DAMPING: {} rejections, mode {}", rejected, after.mode));
        request(Mode::PASSIVE, false, ++request_seq);
        run_for(3000, mode_is(Mode::PASSIVE));
      }
      if (status().mode == Mode::PASSIVE) {
        request(Mode::STANDBY, false, ++request_seq);
        run_for(3000, mode_is(Mode::STANDBY));
      }
      if (status().mode == Mode::STANDBY) {
        run_for(tc.standby_ramp_s() * 1000 + 200, nullptr);
        for (int i = 0; i < 20 && status().mode != Mode::POLICY; ++i) {
          request(Mode::POLICY, false, ++request_seq);
          run_for(500, mode_is(Mode::POLICY));
        }
      }
    }
    if (status().mode == Mode::POLICY) return true;
    ++engage_failures;
    return false;
  };

  record = [&](Fault f, bool ok, double response_ms, double budget_ms, const std::string& why) {
    FaultStats& s = stats[f];
    ++s.injected;
    if (!ok) {
      ++s.wrong;
      if (s.wrong_examples.size() < 3) s.wrong_examples.push_back(why);
      return;
    }
    if (response_ms >= 0) s.worst_ms = std::max(s.worst_ms, response_ms);
    if (response_ms > budget_ms + kLateMarginMs) {
      ++s.late;
    } else {
      ++s.ok;
    }
  };

  run_for(20000, [&] {
    std::lock_guard<std::mutex> lock(seen.mu);
    return seen.have_status && seen.have_state;
  });
  int64_t bad_crc_injected = 0, estops = 0;
  size_t next_fault = 0;
  const auto soak_end = Clock::now() + std::chrono::microseconds(static_cast<int64_t>(o.soak_minutes * 60e6));
  while (Clock::now() < soak_end) {
    if (!engage()) {
      run_for(1000, nullptr);
      continue;
    }
    run_for(rng.Uniform(300, 1500), nullptr);  // a fault at a random tick
    const Fault f = kFaults[next_fault % 6];
    const heft_lcm::gateway_status_t before = status();
    if (before.mode != Mode::POLICY) continue;
    ++next_fault;
    const auto t0 = Clock::now();
    // A stale state in a window (a loaded machine) changes what is due:
    // such a window is counted as disturbed, not judged.
    auto disturbed = [&] {
      if (f == Fault::kStateDropout || status().stale_state_events == before.stale_state_events) return false;
      ++stats[f].disturbed;
      damping_expected = true;
      return true;
    };
    switch (f) {
      case Fault::kVrDropout: {
        // Short of the stale limit, past it, and past it plus the hold.
        const double gap = rng.Uniform(50, 900);
        vr_gap_ms = 0;
        vr_paused_until = t0 + std::chrono::microseconds(static_cast<int64_t>(gap * 1000));
        double response = -1;
        run_for(gap + 300, [&] {
          if (response < 0 && status().stale_vr_events > before.stale_vr_events) response = Ms(t0, Clock::now());
          return false;
        });
        if (disturbed()) break;
        const heft_lcm::gateway_status_t after = status();
        const int64_t events = after.stale_vr_events - before.stale_vr_events;
        // Judged by the gap between the frames actually sent.
        const double real = vr_gap_ms, stale = tc.stale_vr_ms(), hold = tc.stale_vr_hold_s() * 1000;
        const bool standby_due = real > stale + hold + 2 * tick_ms;
        const bool event_due = real > stale + 2 * tick_ms, none_due = real < stale - tick_ms;
        const bool policy_due = real < stale + hold - 2 * tick_ms;
        bool ok = none_due ? events == 0 : event_due ? events == 1 : events <= 1;
        if (standby_due) {
          ok &= after.mode == Mode::STANDBY && after.mode_cause.find("stale VR input") != std::string::npos;
        } else if (policy_due) {
          ok &= after.mode == Mode::POLICY;
        }
        record(f, ok, event_due ? response : -1, stale + tick_ms,
               fmt::format("a {:.0f} ms VR gap gave {} stale-VR events, mode {} ({})", real, events, after.mode,
                           after.mode_cause));
        break;
      }
      case Fault::kStateDropout: {
        const bool long_gap = rng.Uniform(0, 1) < 0.5;
        const double gap = long_gap ? rng.Uniform(120, 600) : rng.Uniform(5, 15);
        {
          std::lock_guard<std::mutex> lock(seen.mu);
          seen.worst_state_gap_ms = 0;
        }
        double response = -1;
        auto watch = [&] {
          if (response < 0 && status().mode == Mode::DAMPING) response = Ms(t0, Clock::now());
          return false;
        };
        sim.Signal(SIGSTOP);
        run_for(gap, watch);
        sim.Signal(SIGCONT);
        run_for(400, watch);
        const heft_lcm::gateway_status_t after = status();
        double seen_gap;
        {
          std::lock_guard<std::mutex> lock(seen.mu);
          seen_gap = seen.worst_state_gap_ms;
        }
        const bool damped = after.mode == Mode::DAMPING && after.mode_cause.find("stale robot state") != std::string::npos;
        // Judged by the gap this process saw, with a band where both are right.
        const bool due = seen_gap > tc.stale_state_ms() + 2 * tick_ms, none_due = seen_gap < tc.stale_state_ms() - tick_ms;
        const bool ok = due ? damped : none_due ? after.mode == Mode::POLICY : true;
        damping_expected = after.mode == Mode::DAMPING;
        record(f, ok, due ? response : -1, tc.stale_state_ms() + tick_ms,
               fmt::format("the sim stopped {:.0f} ms (a {:.0f} ms state gap seen): mode {} ({})", gap, seen_gap,
                           after.mode, after.mode_cause));
        break;
      }
      case Fault::kNanFrame: {
        nan_next = true;
        run_for(200, nullptr);
        if (disturbed()) break;
        const heft_lcm::gateway_status_t after = status();
        const int64_t rejected = after.vr_rejected - before.vr_rejected;
        record(f, rejected == 1 && after.mode == Mode::POLICY, -1, 0,
               fmt::format("a NaN frame gave {} rejections, mode {}", rejected, after.mode));
        break;
      }
      case Fault::kBadCrc: {
        heft_lcm::robot_command_t forged;
        {
          std::lock_guard<std::mutex> lock(seen.mu);
          forged = seen.last_command;
        }
        for (int i = 0; i < 5; ++i) {
          forged.seq = ++intruder_seq;
          SealCommand(forged);
          forged.crc ^= 0x40;
          pub.Publish(lcm_channels::kRobotCommand, forged);
          ++bad_crc_injected;
          run_for(4, nullptr);
        }
        // Checked at the end against the robot's dropped_crc.
        record(f, true, -1, 0, "");
        break;
      }
      case Fault::kEStop: {
        {
          std::lock_guard<std::mutex> lock(seen.mu);
          seen.damping_commands.clear();
        }
        const auto sent = Clock::now();
        request(Mode::DAMPING, true, ++request_seq);
        ++estops;
        damping_expected = true;
        double response = -1;
        run_for(2000, [&] {
          std::lock_guard<std::mutex> lock(seen.mu);
          if (!seen.damping_commands.empty()) response = Ms(sent, seen.damping_commands.front());
          return response >= 0;
        });
        run_for(100, nullptr);
        record(f, response >= 0 && status().mode == Mode::DAMPING, response, tick_ms,
               fmt::format("an e-stop: damping command after {:.1f} ms, mode {}", response, status().mode));
        break;
      }
      case Fault::kDampingLatch:  // probed at each recovery, in engage()
        break;
      case Fault::kOutOfOrder: {
        // A seq already used (the last one, or an older one).
        const int64_t used = (next_fault / 6) % 2 == 0 ? request_seq : request_seq - 1;
        request(Mode::STANDBY, false, used);
        run_for(200, nullptr);
        if (disturbed()) break;
        const heft_lcm::gateway_status_t after = status();
        const int64_t rejected = after.mode_requests_rejected - before.mode_requests_rejected;
        record(f, rejected == 1 && after.mode == Mode::POLICY, -1, 0,
               fmt::format("a used seq {} gave {} rejections, mode {}", used, rejected, after.mode));
        break;
      }
    }
  }

  gateway_stop = true;
  gateway_thread.join();
  run_for(200, nullptr);
  stop = true;
  receiver.join();
  // Every e-stop was answered at once (RunGateway's immediate damping
  // command), not only at the next tick.
  if (summary.emergency_commands != estops) {
    FaultStats& s = stats[Fault::kEStop];
    ++s.wrong;
    s.wrong_examples.push_back(fmt::format("{} e-stops, {} immediate damping commands", estops, summary.emergency_commands));
  }
  sim.Signal(SIGTERM);
  sim.Wait(20);
  int64_t dropped_crc = -1, applied = -1;
  {
    FILE* f = std::fopen(sim_log.c_str(), "r");
    char line[4096];
    while (f != nullptr && std::fgets(line, sizeof line, f) != nullptr) {
      const std::string l(line);
      if (l.rfind("robot sim: ", 0) != 0) continue;
      auto value = [&](const std::string& key) -> int64_t {
        const auto p = l.find(" " + key + "=");
        return p == std::string::npos ? -1 : std::stoll(l.substr(p + key.size() + 2));
      };
      dropped_crc = value("dropped_crc");
      applied = value("commands_applied");
    }
    if (f != nullptr) std::fclose(f);
  }
  if (dropped_crc != bad_crc_injected) {
    FaultStats& s = stats[Fault::kBadCrc];
    ++s.wrong;
    s.wrong_examples.push_back(fmt::format("{} forged commands injected, the robot dropped {} on CRC",
                                           bad_crc_injected, dropped_crc));
  }

  int total = 0, wrong = 0, late = 0, disturbed_total = 0;
  std::string per_kind;
  std::printf("%-18s %8s %6s %6s %6s %9s %12s\n", "fault", "injected", "ok", "late", "wrong", "disturbed",
              "worst_ms");
  for (Fault f : kReported) {
    const FaultStats& s = stats[f];
    std::printf("%-18s %8d %6d %6d %6d %9d %12.1f\n", FaultName(f), s.injected + s.disturbed, s.ok, s.late, s.wrong,
                s.disturbed, s.worst_ms);
    for (const auto& e : s.wrong_examples) std::printf("  wrong: %s\n", e.c_str());
    total += s.injected + s.disturbed;
    wrong += s.wrong;
    late += s.late;
    disturbed_total += s.disturbed;
    per_kind += fmt::format(" {}={}", FaultName(f), s.injected + s.disturbed);
  }
  std::printf("commands checked %lld, violations %lld; the robot applied %lld commands and dropped %lld forged ones "
              "(%lld injected); engage failures %d, damping nobody asked for %d; gateway: %s\n",
              static_cast<long long>(seen.commands_checked), static_cast<long long>(seen.violations),
              static_cast<long long>(applied), static_cast<long long>(dropped_crc),
              static_cast<long long>(bad_crc_injected), engage_failures, spontaneous_damping, summary.Describe().c_str());
  for (const auto& v : seen.violation_examples) std::printf("  violation: %s\n", v.c_str());
  std::printf("soak_minutes=%.1f seed=%llu faults=%d wrong=%d late=%d disturbed=%d command_violations=%lld "
              "commands_checked=%lld worst_estop_ms=%.1f worst_stale_state_ms=%.1f worst_stale_vr_ms=%.1f "
              "engage_failures=%d spontaneous_damping=%d%s\n",
              o.soak_minutes, static_cast<unsigned long long>(o.seed), total, wrong, late, disturbed_total,
              static_cast<long long>(seen.violations), static_cast<long long>(seen.commands_checked),
              stats[Fault::kEStop].worst_ms, stats[Fault::kStateDropout].worst_ms, stats[Fault::kVrDropout].worst_ms,
              engage_failures, spontaneous_damping, per_kind.c_str());
  std::remove(sim_log.c_str());
  // Late (past its budget plus the margin) fails too: the budget is the
  // documented response. The ctest reads the keys instead.
  return wrong == 0 && late == 0 && seen.violations == 0 ? 0 : 1;
}

}  // namespace heft::cli

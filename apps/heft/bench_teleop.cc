#include "apps/heft/bench_teleop.h"
#include "apps/heft/bench_teleop_soak.h"

#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "heft/cluster/process.h"
#include "heft/common/error.h"
#include "heft/common/netns.h"
#include "heft/common/paths.h"
#include "heft/common/rng.h"
#include "heft/eval/precision_check.h"
#include "heft/motion/procedural.h"
#include "heft/rl/deployable_policy.h"
#include "heft/rl/gemv.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/trainer.h"
#include "heft/sim/env_config.h"
#include "heft/teleop/gateway.h"
#include "heft/teleop/gateway_service.h"
#include "heft/teleop/vr_stream.h"
#include "heft/transport/lcm_channels.h"
#include "heft/transport/lcm_endpoint.h"
#include "heft/transport/unitree_dds.h"

namespace heft::cli {
namespace {

using Clock = std::chrono::steady_clock;
constexpr const char* kInsideEnv = "HEFT_BENCH_TELEOP_NETNS";

double Us(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::micro>(b - a).count(); }

// A paper-size student + adapter with the L7 layout, exported as the robot
// PC would load it (random weights: timing does not depend on them).
std::string ExportPaperStudent(const RobotModel& robot, const config::EnvConfig& env, const std::string& train_path,
                               const std::string& out) {
  const config::TrainConfig train = LoadTrainConfig(train_path);
  const auto layouts = BuildObsLayouts(env, robot.num_joints(), robot.num_keypoints());
  RmaLearner learner(train.network(), train.ppo(), LearnerDimsFor(layouts, robot.num_joints()), 1, 1, 1);
  learner.SetPhase(config::TrainConfig::ADAPTER);
  config::CheckpointManifest manifest;
  manifest.set_robot(robot.name());
  manifest.set_num_joints(robot.num_joints());
  manifest.mutable_config()->mutable_network()->CopyFrom(train.network());
  ExportDeployablePolicy(out, manifest, learner.ExportDeployable());
  return out;
}

struct SyntheticRobot {
  const RobotModel& robot;
  int64_t tick = 0;
  heft_lcm::robot_state_t State(int64_t now_us) {
    heft_lcm::robot_state_t s{};
    s.tick = ++tick;
    s.timestamp_us = now_us;
    s.num_joints = robot.num_joints();
    s.q.assign(robot.init_pos().begin(), robot.init_pos().end());
    s.dq.assign(s.num_joints, 0.0f);
    s.tau_est.assign(s.num_joints, 0.0f);
    s.imu_quat[0] = 1;
    s.imu_acc[2] = 9.81f;
    return s;
  }
  // The same state as a robot's LowState_ (tick in ms, motors powered).
  unitree::LowState LowState() {
    unitree::LowState s;
    s.tick = static_cast<uint32_t>(2 * ++tick);
    s.imu_state.quaternion = {1, 0, 0, 0};
    s.imu_state.accelerometer = {0, 0, 9.81f};
    for (int j = 0; j < robot.num_joints(); ++j) {
      s.motor_state[j].mode = unitree::kMotorEnabled;
      s.motor_state[j].q = static_cast<float>(robot.init_pos()[j]);
      s.motor_state[j].temperature = {40, 40};
      s.motor_state[j].vol = 48;
    }
    unitree::Seal(&s);
    return s;
  }
};

heft_lcm::mode_request_t Request(int8_t mode, int64_t seq, int64_t now_us) {
  heft_lcm::mode_request_t r{};
  r.timestamp_us = now_us;
  r.seq = seq;
  r.mode = mode;
  r.source = "bench";
  return r;
}

bool InsideOwnNetns() { return std::getenv(kInsideEnv) != nullptr; }

// Read bandwidth over `bytes` (GB/s): the best of `repeats` passes, each a
// sum of every 64-bit word (resident when the buffer fits a cache).
__attribute__((noinline)) uint64_t SumWords(const uint64_t* w, size_t n) {
  uint64_t a = 0, b = 0, c = 0, d = 0;
  size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    a += w[i];
    b += w[i + 1];
    c += w[i + 2];
    d += w[i + 3];
  }
  for (; i < n; ++i) a += w[i];
  return a + b + c + d;
}
double ReadBandwidthGBps(size_t bytes, int repeats) {
  std::vector<uint64_t> buffer(std::max<size_t>(1, bytes / 8));
  for (size_t i = 0; i < buffer.size(); ++i) buffer[i] = i * 2654435761u;
  volatile uint64_t sink = SumWords(buffer.data(), buffer.size());  // warm
  double best = 1e30;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = Clock::now();
    sink = sink + SumWords(buffer.data(), buffer.size());
    best = std::min(best, std::chrono::duration<double>(Clock::now() - t0).count());
  }
  return buffer.size() * 8 / best / 1e9;
}

// A copy of the export at `path` with its weights at `encoding`.
std::string ExportAt(const std::string& path, config::TensorEncoding encoding) {
  Checkpoint c = ReadCheckpoint(path);
  QuantizeDeployable(encoding, &c.manifest, &c.tensors);
  const std::string out = path + "." + PrecisionName(encoding);
  ExportDeployablePolicy(out, c.manifest, c.tensors);
  return out;
}

}  // namespace

int BenchTeleop(const BenchTeleopOptions& o, int argc, char** argv) {
  // Part 2 sends LCM multicast: only inside a network namespace of our own
  // (never on the external interface). Re-run the whole benchmark there.
  std::string no_netns;
  ReexecInOwnNetworkNamespace(kInsideEnv, argc, argv, &no_netns);
  const bool netns = InsideOwnNetns();
  const bool unitree_dds = o.interface == "unitree";
  if (!unitree_dds && o.interface != "lcm") ThrowError("--interface '{}': expected lcm or unitree", o.interface);
  if (unitree_dds && o.robot != "g1") ThrowError("--interface unitree: the G1 bridge needs --robot g1");
  if (o.soak_minutes > 0) {
    if (unitree_dds) ThrowError("--soak-minutes: runs over LCM only (--interface lcm)");
    if (!netns) ThrowError("--soak-minutes: needs a network namespace of its own ({})", no_netns);
    return TeleopSoak(o);
  }

  auto robot = RobotModel::Load(SourcePath("configs/robots/" + o.robot + ".textproto"));
  const config::EnvConfig env = LoadEnvConfig(SourcePath("configs/env/" + o.robot + "_tracking.textproto"));
  const auto layouts = BuildObsLayouts(env, robot->num_joints(), robot->num_keypoints());
  const std::string train_path =
      o.train_config.empty() ? SourcePath("configs/train/" + o.robot + "_student_paper.textproto") : o.train_config;
  const std::string policy_path = (std::filesystem::temp_directory_path() /
                                   ("heft_bench_teleop_" + std::to_string(getpid()) + ".policy"))
                                      .string();
  const config::TensorEncoding precision = ParsePrecision(o.precision, "--precision");
  const GemvKernel kernel = SelectGemvKernel();
  ExportPaperStudent(*robot, env, train_path, policy_path);
  std::map<config::TensorEncoding, std::string> exports;
  for (auto e : {config::FLOAT32, config::FLOAT16, config::INT8_ROW_SCALED}) exports[e] = ExportAt(policy_path, e);
  DeployablePolicy bare = DeployablePolicy::Load(exports[precision], kernel);
  std::printf("bench teleop: %s, student %d inputs -> latent %d -> %d actions (%s); the gateway's kernel %s, %s "
              "weights (%.1f MB)\n",
              o.robot.c_str(), bare.observation_dim(), bare.latent_dim(), bare.action_dim(), train_path.c_str(),
              GemvKernelName(kernel), PrecisionName(precision), bare.weight_bytes() / 1e6);

  auto specs = SlowWalkSpecs(1, 3);
  specs[0].duration_s = 8.0;
  const Clip clip = GenerateMotion(*robot, specs[0]);
  const VrTrackerMap trackers = MakeVrTrackerMap(*robot, clip);
  config::TeleopConfig tc;
  tc.set_robot(o.robot);

  // Part 1: compute per tick on one core.
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(0, &one);
  const bool pinned = sched_setaffinity(0, sizeof(one), &one) == 0;
  std::vector<double> act_us, tick_us, follower_us;
  std::vector<float> bench_obs(bare.observation_dim());
  {
    Rng rng(7, 0);
    for (auto& x : bench_obs) x = static_cast<float>(rng.Uniform(-1, 1));
  }
  auto time_act = [&](DeployablePolicy& p, std::vector<double>* out) {
    std::vector<float> action(p.action_dim());
    for (int i = 0; i < 50; ++i) p.Act(bench_obs.data(), action.data());
    for (int i = 0; i < o.ticks; ++i) {
      const auto t0 = Clock::now();
      p.Act(bench_obs.data(), action.data());
      out->push_back(Us(t0, Clock::now()));
    }
  };
  // Part 0: every kernel and precision, bare inference.
  std::printf("bare inference on one core (%d ticks each), p50 / p99 us, weight MB read per tick:\n", o.ticks);
  double baseline_p50 = 0, baseline_p99 = 0;
  for (GemvKernel k : {GemvKernel::kBaseline, GemvKernel::kAvx2, GemvKernel::kAvx512}) {
    if (!CpuSupports(k)) {
      std::printf("  %-8s not supported by this CPU\n", GemvKernelName(k));
      continue;
    }
    for (auto e : {config::FLOAT32, config::FLOAT16, config::INT8_ROW_SCALED}) {
      DeployablePolicy p = DeployablePolicy::Load(exports[e], k);
      std::vector<double> us;
      time_act(p, &us);
      if (k == GemvKernel::kBaseline && e == config::FLOAT32) {
        baseline_p50 = Quantile(us, 0.5);
        baseline_p99 = Quantile(us, 0.99);
      }
      std::printf("  %-8s %s  p50 %6.0f  p99 %6.0f  %5.1f MB%s\n", GemvKernelName(k), PrecisionName(e),
                  Quantile(us, 0.5), Quantile(us, 0.99), p.weight_bytes() / 1e6,
                  k == kernel && e == precision ? "  <- the gateway's" : "");
    }
  }
  time_act(bare, &act_us);
  const double weight_mb = bare.weight_bytes() / 1e6;
  const double resident_gbps = ReadBandwidthGBps(bare.weight_bytes(), 20);
  const double dram_gbps = ReadBandwidthGBps(size_t{512} << 20, 3);
  std::printf("read bandwidth: %.1f GB/s over %.1f MB (the weights' size, resident), %.1f GB/s over 512 MB (DRAM); "
              "floor for %.1f MB: %.0f us resident, %.0f us from DRAM\n",
              resident_gbps, weight_mb, dram_gbps, weight_mb, weight_mb * 1e-3 / resident_gbps * 1e6,
              weight_mb * 1e-3 / dram_gbps * 1e6);
  // Part 0's error figures: a trained student on its own rollouts.
  double max_action_error = -1, max_action_error_fp16 = -1, max_action_error_int8 = -1;
  const std::string error_policy =
      o.error_policy.empty() ? SourcePath("models/g1/policies/student.policy") : o.error_policy;
  if (std::filesystem::exists(error_policy)) {
    const Checkpoint trained = ReadCheckpoint(error_policy);
    auto trained_robot = RobotModel::Load(SourcePath("configs/robots/" + trained.manifest.robot() + ".textproto"));
    auto clips = PrecisionCheckClips(*trained_robot, (o.error_observations + 399) / 400);
    const auto recorded =
        RecordStudentObservations(trained, error_policy, trained_robot, clips, o.error_observations);
    const PrecisionError e16 = MeasurePrecisionError(trained, error_policy, config::FLOAT16, recorded, kernel);
    const PrecisionError e8 = MeasurePrecisionError(trained, error_policy, config::INT8_ROW_SCALED, recorded, kernel);
    max_action_error_fp16 = e16.max_action_error;
    max_action_error_int8 = e8.max_action_error;
    max_action_error = precision == config::FLOAT16          ? e16.max_action_error
                       : precision == config::INT8_ROW_SCALED ? e8.max_action_error
                                                              : 0.0;
    std::printf("action error against fp32 (%s, %d observations from its own rollouts, %s kernel): fp16 max %.2e "
                "mean %.2e; int8 max %.2e mean %.2e (budget: max <= 1e-3)\n",
                error_policy.c_str(), e16.observations, GemvKernelName(kernel), e16.max_action_error,
                e16.mean_action_error, e8.max_action_error, e8.mean_action_error);
  } else {
    std::printf("action error: skipped (%s not found); max_action_error=-1 below\n", error_policy.c_str());
  }
  auto run_ticks = [&](const std::string& policy, std::vector<double>* out) {
    TeleopGateway gw(tc, robot, env, LoadTeleopPolicy(policy, *robot, layouts.student));
    SyntheticRobot sr{*robot};
    int64_t now = 1'700'000'000'000'000, seq = 0, frame = 0;
    heft_lcm::robot_command_t cmd;
    auto step = [&] {
      now += 20000;
      gw.OnRobotState(sr.State(now), now - 1000);
      gw.OnVrFrame(ClipVrFrame(clip, trackers, static_cast<int>(frame % clip.num_frames), frame, now - 2000), now);
      ++frame;
      gw.Tick(now, &cmd);
    };
    step();
    gw.OnModeRequest(Request(1, ++seq, now), now);
    for (int i = 0; i < 105; ++i) step();
    gw.OnModeRequest(Request(2, ++seq, now), now);
    if (gw.mode() != TeleopMode::kPolicy) ThrowError("bench teleop: the gateway did not engage the policy");
    for (int i = 0; i < o.ticks; ++i) {
      step();
      out->push_back(gw.last_tick_compute_s() * 1e6);
    }
    if (gw.mode() != TeleopMode::kPolicy) ThrowError("bench teleop: the gateway left the policy mode");
  };
  run_ticks(exports[precision], &tick_us);
  run_ticks("builtin:reference", &follower_us);
  if (pinned) {
    cpu_set_t all;
    CPU_ZERO(&all);
    for (int c = 0; c < static_cast<int>(std::thread::hardware_concurrency()); ++c) CPU_SET(c, &all);
    sched_setaffinity(0, sizeof(all), &all);
  }
  std::printf("compute per tick (%s, %d ticks): gateway p50 %.0f us p99 %.0f us; student+adapter alone p50 %.0f us "
              "p99 %.0f us; gateway without inference (reference follower) p50 %.0f us p99 %.0f us\n",
              pinned ? "one core" : "unpinned", o.ticks, Quantile(tick_us, 0.5), Quantile(tick_us, 0.99),
              Quantile(act_us, 0.5), Quantile(act_us, 0.99), Quantile(follower_us, 0.5), Quantile(follower_us, 0.99));

  // Part 2: over LCM, in this namespace.
  double wire_p50 = 0, wire_p99 = 0, vr_p50 = 0, vr_p99 = 0, lowcmd_p50 = 0, lowcmd_p99 = 0;
  double bridge_p50 = 0, bridge_p99 = 0;
  int64_t lowcmd_frames = 0;
  double live_no_prefetch_p50 = 0, live_no_prefetch_p99 = 0, live_no_prefetch_max = 0;
  GatewayRunSummary run;
  if (netns) {
    LcmEndpoint gw_lcm, pub, sub;
    std::mutex mu;
    std::vector<Clock::time_point> vr_sent, cmd_arrived, lowcmd_arrived;
    // The commands' joint targets, to match each LowCmd_ to the command it
    // carries (the bridge re-sends the latest one at 500 Hz).
    std::vector<std::vector<float>> cmd_q, lowcmd_q;
    std::vector<double> wire;
    std::atomic<bool> policy_on{false}, stop{false};
    std::atomic<int64_t> ping_sent_ns{0};
    sub.Subscribe<heft_lcm::robot_command_t>(lcm_channels::kRobotCommand,
                                             [&](const std::string&, const heft_lcm::robot_command_t& c) {
                                               if (!policy_on) return;
                                               std::lock_guard<std::mutex> lock(mu);
                                               cmd_arrived.push_back(Clock::now());
                                               cmd_q.push_back(c.q_des);
                                             });
    sub.Subscribe<heft_lcm::gateway_status_t>(lcm_channels::kGatewayStatus,
                                              [&](const std::string&, const heft_lcm::gateway_status_t& s) {
                                                policy_on = s.mode == heft_lcm::gateway_status_t::POLICY;
                                              });
    sub.Subscribe<heft_lcm::robot_command_t>("BENCH_PING", [&](const std::string&, const heft_lcm::robot_command_t&) {
      wire.push_back((Clock::now().time_since_epoch().count() - ping_sent_ns.load()) / 1000.0);
    });
    std::thread receiver([&] {
      while (!stop) sub.HandleFor(0.01);
    });
    // LCM's own one-way latency for a command-sized message (the baseline).
    {
      heft_lcm::robot_command_t ping{};
      ping.num_joints = robot->num_joints();
      for (auto* v : {&ping.q_des, &ping.dq_des, &ping.kp, &ping.kd, &ping.tau_ff}) v->assign(ping.num_joints, 0.0f);
      for (int i = 0; i < 500; ++i) {
        ping_sent_ns = Clock::now().time_since_epoch().count();
        pub.Publish("BENCH_PING", ping);
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
    }
    // The live loop, twice: without the policy's prefetch before each tick
    // (prefetch_lead_us 0), then as the gateway runs (the default lead),
    // whose VR-to-command figures are reported.
    std::atomic<bool> gateway_stop{false};
    // --interface unitree: `g1_bridge` as its own process between the
    // gateway and the robot, and the robot's side of rt/lowcmd and
    // rt/lowstate here (one endpoint per thread).
    const std::string bridge_config = (std::filesystem::temp_directory_path() /
                                       ("heft_bench_bridge_" + std::to_string(getpid()) + ".textproto"))
                                          .string();
    unitree::DdsOptions robot_dds;
    robot_dds.interface_name = "lo";
    robot_dds.peers = {"127.0.0.1"};
    robot_dds.reader_depth = 64;
    std::unique_ptr<unitree::LowLevelEndpoint> robot_writer, robot_reader;
    // One bridge for both live runs (a bridge that starts with a run would
    // leave the gateway's first states stale).
    cluster::ChildProcess bridge;
    if (unitree_dds) {
      std::ofstream(bridge_config) << "robot: \"g1\"\ninterface: \"lo\"\npeers: \"127.0.0.1\"\nallow_multicast: false\n";
      robot_writer = std::make_unique<unitree::LowLevelEndpoint>(robot_dds, unitree::LowLevelRole::kRobot);
      robot_reader = std::make_unique<unitree::LowLevelEndpoint>(robot_dds, unitree::LowLevelRole::kRobot);
      bridge = cluster::ChildProcess::Spawn({cluster::ServiceBinary("g1_bridge"), "--config", bridge_config},
                                            bridge_config + ".log");
      const auto deadline = Clock::now() + std::chrono::seconds(20);
      while ((robot_reader->matched_writers() < 1 || robot_writer->matched_readers() < 1) && Clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      if (robot_reader->matched_writers() < 1) ThrowError("g1_bridge did not come up: see {}.log", bridge_config);
    }
    auto run_live = [&](double prefetch_lead_us) {
      {
        std::lock_guard<std::mutex> lock(mu);
        vr_sent.clear();
        cmd_arrived.clear();
        lowcmd_arrived.clear();
        cmd_q.clear();
        lowcmd_q.clear();
      }
      policy_on = false;
      TeleopGateway gw(tc, robot, env, LoadTeleopPolicy(exports[precision], *robot, layouts.student));
      GatewayRunOptions ro;
      ro.duration_s = o.seconds + 3.0;
      ro.auto_engage = true;
      ro.prefetch_lead_us = prefetch_lead_us;
      GatewayRunSummary summary;
      std::thread gateway([&] { summary = RunGateway(gw, gw_lcm, ro, gateway_stop); });
      std::atomic<bool> bridge_stop{false};
      std::thread lowcmd_receiver;
      if (unitree_dds) {
        lowcmd_receiver = std::thread([&] {
          std::vector<unitree::LowCmd> cmds;
          while (!bridge_stop) {
            if (!robot_reader->WaitForData(0.01)) continue;
            cmds.clear();
            robot_reader->TakeCommands(&cmds);
            const auto t = Clock::now();
            if (!policy_on) continue;
            std::lock_guard<std::mutex> lock(mu);
            for (const auto& c : cmds) {
              lowcmd_arrived.push_back(t);
              std::vector<float> q(robot->num_joints());
              for (int j = 0; j < robot->num_joints(); ++j) q[j] = c.motor_cmd[j].q;
              lowcmd_q.push_back(std::move(q));
            }
          }
        });
      }
      // The robot at 500 Hz, VR frames at random phases (15-25 ms apart) so
      // their latencies sample the whole tick.
      std::mt19937 rng(11);
      std::uniform_int_distribution<int> gap_us(15000, 25000);
      SyntheticRobot sr{*robot};
      const auto end = Clock::now() + std::chrono::duration<double>(o.seconds + 3.0);
      auto next_vr = Clock::now();
      int64_t frame = 0;
      while (Clock::now() < end) {
        if (unitree_dds) {
          robot_writer->Write(sr.LowState());
        } else {
          pub.Publish(lcm_channels::kRobotState, sr.State(RealtimeNowUs()));
        }
        if (Clock::now() >= next_vr) {
          const auto f = ClipVrFrame(clip, trackers, static_cast<int>(frame % clip.num_frames), frame, RealtimeNowUs());
          const auto t = Clock::now();
          pub.Publish(lcm_channels::kVrFrame, f);
          if (policy_on) {
            std::lock_guard<std::mutex> lock(mu);
            vr_sent.push_back(t);
          }
          ++frame;
          next_vr += std::chrono::microseconds(gap_us(rng));
        }
        std::this_thread::sleep_for(std::chrono::microseconds(2000));
      }
      gateway.join();
      if (unitree_dds) {
        bridge_stop = true;
        lowcmd_receiver.join();
      }
      return summary;
    };
    const GatewayRunSummary no_prefetch = run_live(0.0);
    run = run_live(GatewayRunOptions().prefetch_lead_us);
    live_no_prefetch_p50 = no_prefetch.compute_p50_us;
    live_no_prefetch_p99 = no_prefetch.compute_p99_us;
    live_no_prefetch_max = no_prefetch.compute_max_us;
    stop = true;
    receiver.join();
    // Each VR frame to the first command on the wire after it.
    std::vector<double> vr_us, vr_lowcmd_us, bridge_us;
    {
      std::lock_guard<std::mutex> lock(mu);
      for (const auto& s : vr_sent) {
        auto it = std::lower_bound(cmd_arrived.begin(), cmd_arrived.end(), s);
        if (it == cmd_arrived.end()) continue;
        vr_us.push_back(Us(s, *it));
        if (!unitree_dds) continue;
        // The first LowCmd_ after that command that carries its targets.
        const auto& q = cmd_q[static_cast<size_t>(it - cmd_arrived.begin())];
        // From the VR frame on: the bridge's forward may reach the robot
        // side before this process's LCM thread stamps the command.
        for (size_t k = static_cast<size_t>(std::lower_bound(lowcmd_arrived.begin(), lowcmd_arrived.end(), s) -
                                            lowcmd_arrived.begin());
             k < lowcmd_arrived.size(); ++k) {
          if (lowcmd_q[k] == q) {
            vr_lowcmd_us.push_back(Us(s, lowcmd_arrived[k]));
            bridge_us.push_back(std::max(0.0, Us(*it, lowcmd_arrived[k])));
            break;
          }
        }
      }
    }
    if (unitree_dds) {
      lowcmd_p50 = Quantile(vr_lowcmd_us, 0.5);
      lowcmd_p99 = Quantile(vr_lowcmd_us, 0.99);
      bridge_p50 = Quantile(bridge_us, 0.5);
      bridge_p99 = Quantile(bridge_us, 0.99);
      lowcmd_frames = static_cast<int64_t>(vr_lowcmd_us.size());
      bridge.Stop(5);
      std::filesystem::remove(bridge_config);
      std::filesystem::remove(bridge_config + ".log");
    }
    wire_p50 = Quantile(wire, 0.5);
    wire_p99 = Quantile(wire, 0.99);
    vr_p50 = Quantile(vr_us, 0.5);
    vr_p99 = Quantile(vr_us, 0.99);
    std::printf("over LCM (udpm in the benchmark's own network namespace): VR frame -> command on the wire p50 %.0f "
                "us p99 %.0f us over %zu frames (includes the wait for the next 20 ms tick); LCM one-way %.0f / "
                "%.0f us; tick jitter p50 %.0f us p99 %.0f us; %s\n",
                vr_p50, vr_p99, vr_us.size(), wire_p50, wire_p99, run.jitter_p50_us, run.jitter_p99_us,
                run.final_mode.c_str());
    if (unitree_dds) {
      std::printf("through g1_bridge (its own process; the robot on Unitree DDS over lo): VR frame -> LowCmd_ "
                  "on rt/lowcmd p50 %.0f us p99 %.0f us over %lld frames, against VR frame -> command on LCM p50 "
                  "%.0f us p99 %.0f us in the same run; the bridge (command on LCM -> its LowCmd_ at the robot) "
                  "p50 %.0f us p99 %.0f us\n",
                  lowcmd_p50, lowcmd_p99, static_cast<long long>(lowcmd_frames), vr_p50, vr_p99, bridge_p50,
                  bridge_p99);
    }
    // The same tick in the live 50 Hz loop, with the robot's 500 Hz state
    // and the VR frames arriving between ticks (the weights may leave the
    // caches between ticks; the standby ticks before engaging are in too).
    std::printf("compute per tick in the live loop (%lld ticks each, unpinned, with LCM traffic): weights prefetched "
                "%.0f us before each tick p50 %.0f us p99 %.0f us max %.0f us; without the prefetch p50 %.0f us p99 "
                "%.0f us max %.0f us\n",
                static_cast<long long>(run.ticks), GatewayRunOptions().prefetch_lead_us, run.compute_p50_us,
                run.compute_p99_us, run.compute_max_us, live_no_prefetch_p50, live_no_prefetch_p99, live_no_prefetch_max);
  } else {
    std::printf("over LCM: skipped (%s; LCM multicast is never sent on the external interface); its keys below "
                "read 0, netns=0\n",
                no_netns.c_str());
  }
  std::filesystem::remove(policy_path);
  for (const auto& [e, path] : exports) std::filesystem::remove(path);
  const double tick_p99 = Quantile(tick_us, 0.99);
  // The student's future steps: the reference's "now" lags the newest VR
  // frame by this much on top of vr_to_command (docs/teleop.md).
  const double reference_delay_ms = [&] {
    TeleopGateway gw(tc, robot, env, LoadTeleopPolicy("builtin:reference", *robot, layouts.student));
    return gw.reference_delay_ticks() * gw.tick_s() * 1000.0;
  }();
  std::printf(
      "robot=%s compute_p50_us=%.1f compute_p99_us=%.1f inference_p50_us=%.1f inference_p99_us=%.1f "
      "compute_over_inference_p50=%.3f compute_p99_over_1ms_goal=%.3f compute_p99_over_20ms_tick=%.4f "
      "follower_p50_us=%.1f vr_to_command_p50_us=%.0f vr_to_command_p99_us=%.0f lcm_one_way_p50_us=%.0f "
      "lcm_one_way_p99_us=%.0f jitter_p50_us=%.0f jitter_p99_us=%.0f reference_delay_ms=%.0f pinned_one_core=%d "
      "netns=%d deploy_march=%s kernel=%s precision=%s weight_mb=%.2f baseline_inference_p50_us=%.1f "
      "baseline_inference_p99_us=%.1f inference_p99_over_baseline=%.3f compute_p99_over_500us_goal=%.3f "
      "resident_gbps=%.1f dram_gbps=%.1f max_action_error=%.2e max_action_error_fp16=%.2e max_action_error_int8=%.2e "
      "live_compute_p50_us=%.1f live_compute_p99_us=%.1f live_no_prefetch_p50_us=%.1f live_no_prefetch_p99_us=%.1f "
      "interface=%s vr_to_lowcmd_p50_us=%.0f vr_to_lowcmd_p99_us=%.0f bridge_p50_us=%.0f bridge_p99_us=%.0f\n",
      o.robot.c_str(), Quantile(tick_us, 0.5), tick_p99, Quantile(act_us, 0.5), Quantile(act_us, 0.99),
      Quantile(tick_us, 0.5) / std::max(1e-9, Quantile(act_us, 0.5)), tick_p99 / 1000.0, tick_p99 / 20000.0,
      Quantile(follower_us, 0.5), vr_p50, vr_p99, wire_p50, wire_p99, run.jitter_p50_us, run.jitter_p99_us,
      reference_delay_ms, pinned ? 1 : 0, netns ? 1 : 0, DeployablePolicyMarch(), GemvKernelName(kernel),
      PrecisionName(precision), weight_mb, baseline_p50, baseline_p99,
      Quantile(act_us, 0.99) / std::max(1e-9, baseline_p99), tick_p99 / 500.0, resident_gbps, dram_gbps,
      max_action_error, max_action_error_fp16, max_action_error_int8, run.compute_p50_us, run.compute_p99_us, live_no_prefetch_p50, live_no_prefetch_p99,
      o.interface.c_str(), lowcmd_p50, lowcmd_p99, bridge_p50, bridge_p99);
  return 0;
}

}  // namespace heft::cli

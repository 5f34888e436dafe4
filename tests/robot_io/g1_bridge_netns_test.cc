// The G1 chain as processes in this binary's own network namespace:
// `heft vr replay` -> teleop_gateway -> LCM -> g1_bridge -> Unitree DDS
// (rt/lowcmd, rt/lowstate on lo) -> `heft robot sim --interface unitree`.
// The test process reads rt/lowcmd itself (what a robot would receive) and
// plays the faults: a stale gateway, corrupted LowCmd_s, a bridge restart,
// an e-stop, and bad LowState_s.
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "fmt/format.h"
#include "heft/cluster/process.h"
#include "heft/common/netns.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/motion_library.h"
#include "heft/robot/robot_model.h"
#include "heft/transport/lcm_channels.h"
#include "heft/transport/lcm_endpoint.h"
#include "heft/transport/unitree_dds.h"
#include "tests/testing/process_logs.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

using Clock = std::chrono::steady_clock;
using testing::PumpUntil;
using testing::ReadAll;
using testing::SummaryLine;
constexpr const char* kInsideEnv = "HEFT_G1_BRIDGE_NETNS";
std::string g_skip_reason;

class G1BridgeNetns : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!g_skip_reason.empty()) GTEST_SKIP() << g_skip_reason;
  }
};

unitree::DdsOptions LoopbackDds() {
  unitree::DdsOptions o;
  o.interface_name = "lo";
  o.peers = {"127.0.0.1"};
  o.reader_depth = 64;
  return o;
}

std::string BridgeConfig(const testing::TempDir& dir) {
  const std::string path = dir.File("bridge.textproto");
  std::ofstream(path) << "robot: \"g1\"\ninterface: \"lo\"\npeers: \"127.0.0.1\"\nallow_multicast: false\n";
  return path;
}

cluster::ChildProcess SpawnBridge(const testing::TempDir& dir, const std::string& log, bool dry_run = false) {
  std::vector<std::string> argv = {cluster::ServiceBinary("g1_bridge"), "--config", BridgeConfig(dir)};
  if (dry_run) argv.push_back("--dry-run");
  return cluster::ChildProcess::Spawn(argv, dir.File(log));
}

bool IsDamping(const unitree::LowCmd& c) {
  for (int j = 0; j < 29; ++j) {
    if (c.motor_cmd[j].kp != 0.0f || !(c.motor_cmd[j].kd > 0.0f)) return false;
  }
  return true;
}

// What reaches rt/lowcmd, with each sample's source timestamp (the
// bridge's CLOCK_REALTIME at its write, ns): timings do not depend on when
// this process gets round to taking them.
struct Wire {
  explicit Wire(unitree::LowLevelEndpoint& e) : endpoint(e) {}
  unitree::LowLevelEndpoint& endpoint;
  std::vector<std::pair<int64_t, unitree::LowCmd>> commands;
  void Poll() {
    batch.clear();
    stamps.clear();
    endpoint.TakeCommands(&batch, &stamps);
    for (size_t i = 0; i < batch.size(); ++i) commands.emplace_back(stamps[i], batch[i]);
  }
  std::vector<unitree::LowCmd> batch;
  std::vector<int64_t> stamps;
};

// A summary value as a number; -1 if the key is missing (the assertion on
// it then fails instead of throwing).
int64_t Int(std::map<std::string, std::string>& kv, const std::string& key) {
  const auto it = kv.find(key);
  return it == kv.end() || it->second.empty() ? -1 : std::stoll(it->second);
}

bool SameCommand(const unitree::LowCmd& a, const unitree::LowCmd& b) {
  for (int j = 0; j < 29; ++j) {
    if (a.motor_cmd[j].q != b.motor_cmd[j].q || a.motor_cmd[j].kp != b.motor_cmd[j].kp) return false;
  }
  return true;
}

// Pumps LCM and the wire together in 2 ms slices.
bool Pump(LcmEndpoint& lcm, Wire& wire, const std::function<bool()>& done, double seconds) {
  return PumpUntil(
      lcm,
      [&] {
        wire.Poll();
        return done();
      },
      seconds, 0.002);
}

TEST_F(G1BridgeNetns, TheGatewayDrivesTheSimulatedG1ThroughTheBridgeAndEveryFaultEndsInDamping) {
  auto robot = RobotModel::Load(testing::RobotSpec("g1"));
  testing::TempDir dir;
  const Clip clip = MakeSquatSwayClip(*robot, 30.0, 0.1);
  {
    MotionLibraryWriter writer(dir.File("lib"), robot->name(), robot->joint_names(), robot->keypoint_names(), clip.fps);
    writer.Add(clip, nullptr, "builtin");
    writer.Finish();
  }
  // The scripted reference follower, and a gateway that tolerates a stale
  // robot state for 5 s: this test is of the bridge's watchdog, so the
  // gateway must stay in POLICY while the bridge is stopped and restarted
  // (the gateway's own limits are tested to the tick in gateway_test.cc).
  const std::string teleop = dir.File("teleop.textproto");
  std::ofstream(teleop) << "robot: \"g1\"\npolicy: \"builtin:reference\"\n"
                        << "stale_state_ms: 5000\nstale_vr_ms: 1000\nmax_vr_frame_age_ms: 2000\n";
  LcmEndpoint lcm;
  heft_lcm::gateway_status_t status{};
  status.mode = -1;
  lcm.Subscribe<heft_lcm::gateway_status_t>(lcm_channels::kGatewayStatus,
                                            [&](const std::string&, const heft_lcm::gateway_status_t& s) { status = s; });
  unitree::LowLevelEndpoint robot_side(LoopbackDds(), unitree::LowLevelRole::kRobot);
  unitree::LowLevelEndpoint intruder(LoopbackDds(), unitree::LowLevelRole::kController);
  Wire wire(robot_side);

  // The band holds the pelvis throughout: the faults below leave the robot
  // in damping for up to a second, and this test is of the chain.
  auto sim = cluster::ChildProcess::Spawn({cluster::ServiceBinary("heft"), "robot", "sim", "--robot", "g1",
                                           "--interface", "unitree", "--dds-interface", "lo", "--dds-peer",
                                           "127.0.0.1", "--mode-machine", "9", "--gantry-s", "1000"},
                                          dir.File("sim.log"));
  auto bridge = SpawnBridge(dir, "bridge1.log");
  auto gateway = cluster::ChildProcess::Spawn(
      {cluster::ServiceBinary("teleop_gateway"), "--config", teleop, "--auto-engage"},
      dir.File("gateway.log"));
  ASSERT_TRUE(Pump(lcm, wire, [&] { return status.mode == heft_lcm::gateway_status_t::STANDBY; }, 20))
      << ReadAll(gateway.log_path()) << ReadAll(bridge.log_path()) << ReadAll(sim.log_path());
  auto replay = cluster::ChildProcess::Spawn(
      {cluster::ServiceBinary("heft"), "vr", "replay", dir.File("lib"), "--clean", "--loop"}, dir.File("vr.log"));
  ASSERT_TRUE(Pump(lcm, wire, [&] { return status.mode == heft_lcm::gateway_status_t::POLICY; }, 20))
      << ReadAll(gateway.log_path());
  Pump(lcm, wire, [] { return false; }, 2.0);
  ASSERT_FALSE(wire.commands.empty()) << "nothing reached rt/lowcmd\n" << ReadAll(bridge.log_path());
  const unitree::LowCmd& sample = wire.commands.back().second;
  EXPECT_TRUE(unitree::CrcValid(sample));
  EXPECT_EQ(sample.mode_machine, 9) << "the bridge echoes the robot's mode_machine";
  EXPECT_FALSE(IsDamping(sample)) << "in POLICY the bridge forwards the gateway's PD command";
  for (const auto& [t, c] : wire.commands) ASSERT_TRUE(unitree::CrcValid(c));

  // 1. A stale gateway: stopped for 0.5 s. The bridge re-sends its last
  // command until that is 50 ms old, then its own watchdog sends damping.
  const size_t mark = wire.commands.size();
  gateway.Signal(SIGSTOP);
  Pump(lcm, wire, [] { return false; }, 0.5);
  gateway.Signal(SIGCONT);
  size_t first_damping = wire.commands.size();
  for (size_t i = mark; i < wire.commands.size(); ++i) {
    if (IsDamping(wire.commands[i].second)) {
      first_damping = i;
      break;
    }
  }
  ASSERT_LT(first_damping, wire.commands.size()) << "no damping while the gateway was stopped\n"
                                                 << ReadAll(bridge.log_path());
  ASSERT_GT(first_damping, 0u) << "no PD command before the damping";
  // The last command the gateway sent: the first LowCmd_ that carried it
  // (its immediate forward) starts its 50 ms.
  size_t first_of_last = first_damping - 1;
  while (first_of_last > 0 && SameCommand(wire.commands[first_of_last - 1].second, wire.commands[first_damping - 1].second)) {
    --first_of_last;
  }
  const double held_ms = (wire.commands[first_damping].first - wire.commands[first_of_last].first) * 1e-6;
  std::printf("stale gateway: its last command was re-sent for %.1f ms, then damping (time-out 50 ms)\n", held_ms);
  // The 50 ms run from the command's stamp, so the first LowCmd_ that
  // carried it went out its LCM transit later: not much before 50 ms (a
  // 15 ms transit allowed on a loaded machine), and within 50 ms plus a
  // send period plus a margin.
  EXPECT_GE(held_ms, 35.0) << "the bridge damped long before the command's time-out";
  EXPECT_LT(held_ms, 50.0 + 2.0 + 250.0) << "the bridge's watchdog was late";
  // Once it runs again, the bridge follows it again.
  wire.commands.clear();
  ASSERT_TRUE(Pump(lcm, wire, [&] { return !wire.commands.empty() && !IsDamping(wire.commands.back().second); }, 5))
      << ReadAll(gateway.log_path());

  // 2. The bridge stops; an intruder floods rt/lowcmd with LowCmd_s whose
  // CRC is wrong: the sim drops them all and falls back to damping.
  bridge.Signal(SIGSTOP);
  unitree::LowCmd forged = sample;
  unitree::Seal(&forged);
  forged.crc ^= 0x1;
  for (int i = 0; i < 150; ++i) {
    intruder.Write(forged);
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  // 3. A bridge restart: the stopped one is killed and a new one starts.
  bridge.Signal(SIGKILL);
  bridge.Wait(5);
  wire.commands.clear();
  auto bridge2 = SpawnBridge(dir, "bridge2.log");
  ASSERT_TRUE(Pump(lcm, wire, [&] { return !wire.commands.empty() && !IsDamping(wire.commands.back().second); }, 10))
      << ReadAll(bridge2.log_path());
  ASSERT_EQ(status.mode, heft_lcm::gateway_status_t::POLICY) << ReadAll(gateway.log_path());

  // 4. E-stop: the first damping LowCmd_ must follow within a gateway tick.
  Pump(lcm, wire, [] { return false; }, 1.0);
  wire.commands.clear();
  heft_lcm::mode_request_t estop{};
  estop.timestamp_us = RealtimeNowUs();
  estop.seq = 1;
  estop.estop = true;
  estop.mode = heft_lcm::mode_request_t::DAMPING;
  estop.source = "test";
  const int64_t sent_ns = RealtimeNowUs() * 1000;
  ASSERT_TRUE(lcm.Publish(lcm_channels::kModeRequest, estop));
  auto damping_after_estop = [&] {
    for (const auto& [t, c] : wire.commands) {
      if (IsDamping(c)) return true;
    }
    return false;
  };
  ASSERT_TRUE(Pump(lcm, wire, damping_after_estop, 2.0)) << ReadAll(gateway.log_path());
  double estop_ms = -1;
  for (const auto& [t, c] : wire.commands) {
    if (IsDamping(c)) {
      estop_ms = (t - sent_ns) * 1e-6;
      break;
    }
  }
  // And at the sim: its log stamps the first damping LowCmd_ it applies
  // after a PD one (CLOCK_REALTIME).
  double sim_estop_ms = -1;
  Pump(lcm, wire, [&] {
    const std::string log = ReadAll(sim.log_path());
    for (size_t p = log.find("damping LowCmd_ applied at realtime_us="); p != std::string::npos;
         p = log.find("damping LowCmd_ applied at realtime_us=", p + 1)) {
      const int64_t us = std::stoll(log.substr(p + std::strlen("damping LowCmd_ applied at realtime_us=")));
      if (us * 1000 >= sent_ns) {
        sim_estop_ms = (us * 1000 - sent_ns) * 1e-6;
        return true;
      }
    }
    return false;
  }, 3.0);
  std::printf("e-stop -> first damping LowCmd_ on rt/lowcmd: %.2f ms; applied by the sim: %.2f ms\n", estop_ms,
              sim_estop_ms);
  ASSERT_GE(sim_estop_ms, 0) << "the sim never applied the e-stop's damping\n" << ReadAll(sim.log_path());
  EXPECT_LT(sim_estop_ms, 20.0 + 250.0) << "one tick, plus the margin of a loaded machine";
  // One tick is 20 ms; across four processes on a loaded 2-core machine a
  // process can stall for a few hundred ms, so the bound is a margin (the
  // gateway's answer is tested to the tick in gateway_test.cc).
  EXPECT_LT(estop_ms, 500.0);

  replay.Stop(5);
  gateway.Signal(SIGTERM);
  ASSERT_TRUE(gateway.Wait(30)) << ReadAll(gateway.log_path());
  bridge2.Signal(SIGTERM);
  ASSERT_TRUE(bridge2.Wait(30));
  sim.Signal(SIGTERM);
  ASSERT_TRUE(sim.Wait(30));
  EXPECT_EQ(gateway.exit_code(), 0) << ReadAll(gateway.log_path());
  EXPECT_EQ(bridge2.exit_code(), 0) << ReadAll(bridge2.log_path());
  EXPECT_EQ(sim.exit_code(), 0) << ReadAll(sim.log_path());
  const std::string sim_log = ReadAll(sim.log_path());
  auto rs = SummaryLine(sim.log_path(), "robot sim: ");
  auto b1 = SummaryLine(bridge.log_path(), "g1_bridge: ");
  auto b2 = SummaryLine(bridge2.log_path(), "g1_bridge: ");
  auto gw = SummaryLine(gateway.log_path(), "teleop_gateway: ");
  std::printf("robot sim: dropped_crc=%s watchdog_events=%s lowcmd_damping=%s commands_applied=%s; restarted "
              "g1_bridge: lowcmd_written=%s lowcmd_damping=%s states_published=%s watchdog_events=%s\n",
              rs["dropped_crc"].c_str(), rs["watchdog_events"].c_str(), rs["lowcmd_damping"].c_str(),
              rs["commands_applied"].c_str(), b2["lowcmd_written"].c_str(), b2["lowcmd_damping"].c_str(),
              b2["states_published"].c_str(), b2["watchdog_events"].c_str());
  EXPECT_GT(Int(rs, "dropped_crc"), 0) << "the forged LowCmd_s reached the sim and were dropped";
  EXPECT_GE(Int(rs, "watchdog_events"), 1) << "the sim fell back to damping\n" << sim_log;
  EXPECT_GT(Int(rs, "lowcmd_damping"), 0) << "damping LowCmd_s were applied";
  EXPECT_EQ(Int(rs, "dropped_invalid"), 0);
  EXPECT_EQ(Int(b2, "commands_rejected_crc"), 0);
  EXPECT_EQ(Int(b2, "states_rejected_crc"), 0);
  EXPECT_EQ(Int(b2, "states_rejected_invalid"), 0);
  EXPECT_EQ(Int(b2, "states_rejected_motors"), 0);
  EXPECT_EQ(Int(b2, "write_failures"), 0);
  EXPECT_GT(Int(b2, "states_published"), 200);
  EXPECT_EQ(Int(gw, "state_rejected"), 0);
  EXPECT_EQ(Int(gw, "commands_refused"), 0);
  // The first bridge was killed and left no summary: its log holds its
  // watchdog's line from the stopped gateway.
  EXPECT_TRUE(b1.empty());
  EXPECT_NE(ReadAll(bridge.log_path()).find("sending damping"), std::string::npos) << ReadAll(bridge.log_path());
}

// Bad LowState_s from a robot that is not the configured one (or broken):
// none of them is forwarded, and with no valid state nothing is sent on
// rt/lowcmd even while valid commands arrive. A dry run sends nothing at all.
TEST_F(G1BridgeNetns, BadLowStatesAreDroppedAndNothingReachesLowCmdNorInADryRun) {
  auto robot = RobotModel::Load(testing::RobotSpec("g1"));
  for (const bool dry_run : {false, true}) {
    SCOPED_TRACE(dry_run ? "dry run" : "live");
    testing::TempDir dir;
    LcmEndpoint lcm;
    int64_t forwarded = 0;
    lcm.Subscribe<heft_lcm::robot_state_t>(lcm_channels::kRobotState,
                                           [&](const std::string&, const heft_lcm::robot_state_t&) { ++forwarded; });
    unitree::LowLevelEndpoint robot_side(LoopbackDds(), unitree::LowLevelRole::kRobot);
    Wire wire(robot_side);
    auto bridge = SpawnBridge(dir, "bridge.log", dry_run);
    const auto deadline = Clock::now() + std::chrono::seconds(20);
    while (!dry_run && robot_side.matched_writers() < 1 && Clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    while (robot_side.matched_readers() < 1 && Clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ASSERT_GE(robot_side.matched_readers(), 1) << ReadAll(bridge.log_path());
    if (dry_run) {
      EXPECT_EQ(robot_side.matched_writers(), 0) << "a dry run has no rt/lowcmd writer";
    } else {
      ASSERT_GE(robot_side.matched_writers(), 1) << ReadAll(bridge.log_path());
    }
    // Valid commands from the "gateway" all along.
    heft_lcm::robot_command_t cmd;
    cmd.num_joints = robot->num_joints();
    cmd.q_des.assign(robot->default_pos().begin(), robot->default_pos().end());
    cmd.dq_des.assign(cmd.num_joints, 0.0f);
    cmd.tau_ff.assign(cmd.num_joints, 0.0f);
    cmd.kp.assign(robot->kp().begin(), robot->kp().end());
    cmd.kd.assign(robot->kd().begin(), robot->kd().end());
    auto base = [&](uint32_t tick) {
      unitree::LowState s;
      s.tick = tick;
      s.imu_state.quaternion = {1, 0, 0, 0};
      for (int j = 0; j < 29; ++j) {
        s.motor_state[j].q = static_cast<float>(robot->default_pos()[j]);
        s.motor_state[j].temperature = {40, 40};
        s.motor_state[j].vol = 48;
      }
      return s;
    };
    uint32_t tick = 0;
    auto send_bad_states = [&](int rounds) {
      for (int i = 0; i < rounds; ++i) {
        unitree::LowState crc = base(tick += 2);
        unitree::Seal(&crc);
        crc.crc += 1;
        unitree::LowState nan = base(tick += 2);
        nan.imu_state.gyroscope[1] = std::numeric_limits<float>::quiet_NaN();
        unitree::Seal(&nan);
        unitree::LowState motors = base(tick += 2);  // a 35-motor robot
        for (int j = 29; j < 35; ++j) motors.motor_state[j] = motors.motor_state[0];
        unitree::Seal(&motors);
        for (const auto* s : {&crc, &nan, &motors}) robot_side.Write(*s);
        cmd.seq = tick;
        cmd.timestamp_us = RealtimeNowUs();  // the sender's CLOCK_REALTIME, as the gateway stamps
        SealCommand(cmd);
        lcm.Publish(lcm_channels::kRobotCommand, cmd);
        PumpUntil(lcm, [] { return false; }, 0.01);
        wire.Poll();
      }
    };
    send_bad_states(100);
    EXPECT_TRUE(wire.commands.empty()) << "a LowCmd_ went out without a valid LowState_";
    EXPECT_EQ(forwarded, 0) << "a bad LowState_ was forwarded";
    // One valid state: from then on the commands go out (unless dry run).
    unitree::LowState good = base(tick += 2);
    unitree::Seal(&good);
    for (int i = 0; i < 50; ++i) {
      good.tick = (tick += 2);
      unitree::Seal(&good);
      robot_side.Write(good);
      cmd.seq = tick;
      cmd.timestamp_us = RealtimeNowUs();
      SealCommand(cmd);
      lcm.Publish(lcm_channels::kRobotCommand, cmd);
      PumpUntil(lcm, [] { return false; }, 0.01);
      wire.Poll();
    }
    EXPECT_GT(forwarded, 0);
    if (dry_run) {
      EXPECT_TRUE(wire.commands.empty()) << "a dry run wrote on rt/lowcmd";
    } else {
      EXPECT_FALSE(wire.commands.empty());
    }
    bridge.Signal(SIGTERM);
    ASSERT_TRUE(bridge.Wait(20));
    EXPECT_EQ(bridge.exit_code(), 0) << ReadAll(bridge.log_path());
    auto b = SummaryLine(bridge.log_path(), "g1_bridge: ");
    const std::string log = ReadAll(bridge.log_path());
    EXPECT_GE(Int(b, "states_rejected_crc"), 50) << log;
    EXPECT_GE(Int(b, "states_rejected_invalid"), 50) << log;
    EXPECT_GE(Int(b, "states_rejected_motors"), 50) << log;
    if (dry_run) {
      EXPECT_EQ(Int(b, "lowcmd_written"), 0) << log;
    }
    EXPECT_NE(log.find("bad CRC"), std::string::npos) << log;
    EXPECT_NE(log.find("has 29 motors"), std::string::npos) << log;
    if (dry_run) {
      EXPECT_NE(log.find("dry run, would send: LowCmd_"), std::string::npos) << log;
      EXPECT_GT(Int(b, "dry_run_prints"), 0) << log;
    }
  }
}

TEST_F(G1BridgeNetns, ABridgeConfigNamingNoInterfaceIsRefused) {
  testing::TempDir dir;
  const std::string path = dir.File("bridge.textproto");
  std::ofstream(path) << "robot: \"g1\"\n";
  auto bridge = cluster::ChildProcess::Spawn({cluster::ServiceBinary("g1_bridge"), "--config", path},
                                             dir.File("bridge.log"));
  ASSERT_TRUE(bridge.Wait(20));
  EXPECT_EQ(bridge.exit_code(), 2);
  EXPECT_NE(ReadAll(bridge.log_path()).find("field interface: empty"), std::string::npos)
      << ReadAll(bridge.log_path());
}

}  // namespace
}  // namespace heft

int main(int argc, char** argv) {
  heft::ReexecInOwnNetworkNamespace(heft::kInsideEnv, argc, argv, &heft::g_skip_reason);
  if (!heft::g_skip_reason.empty()) heft::g_skip_reason += ": G1 bridge process tests skipped";
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

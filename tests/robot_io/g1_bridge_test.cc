// Unitree's CRC against vectors computed independently, the unitree_hg
// C-struct images, the G1 bridge's safety logic on a synthetic clock, and
// the DDS endpoint over loopback with Cyclone.
#include <chrono>
#include <cmath>
#include <limits>
#include <thread>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/robot/robot_model.h"
#include "heft/robot_io/g1_bridge.h"
#include "heft/transport/lcm_messages.h"
#include "heft/transport/unitree_dds.h"
#include "heft/transport/unitree_messages.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

using unitree::LowCmd;
using unitree::LowState;

// Expected values computed by polynomial division over GF(2) (the CRC's
// definition, (0xFFFFFFFF x^n + M(x) x^32) mod P(x), with Python integers,
// not this loop), checked there against CRC-32/MPEG-2's catalogue value
// 0x0376E6E7 for "123456789". Word CRCs equal MPEG-2 over each word's
// big-endian bytes.
TEST(UnitreeCrc, MatchesVectorsComputedFromTheDefinition) {
  EXPECT_EQ(unitree::Crc32Core(nullptr, 0), 0xFFFFFFFFu);
  const uint32_t zero = 0;
  EXPECT_EQ(unitree::Crc32Core(&zero, 1), 0xC704DD7Bu);
  const uint32_t ascii[2] = {0x31323334u, 0x35363738u};  // "12345678"
  EXPECT_EQ(unitree::Crc32Core(ascii, 2), 0x49E3C2FBu);
  const uint32_t beef = 0xDEADBEEFu;
  EXPECT_EQ(unitree::Crc32Core(&beef, 1), 0x81DA1A18u);
}

LowCmd VectorLowCmd() {
  LowCmd cmd;
  cmd.mode_pr = 0;
  cmd.mode_machine = 5;
  for (int i = 0; i < 29; ++i) {
    auto& m = cmd.motor_cmd[i];
    m.mode = 1;
    m.q = static_cast<float>(0.1 * i);
    m.dq = static_cast<float>(-0.01 * i);
    m.tau = 0.5f;
    m.kp = static_cast<float>(40.0 + i);
    m.kd = static_cast<float>(1.0 + 0.25 * i);
  }
  return cmd;
}

LowState VectorLowState() {
  LowState s;
  s.version = {1, 2};
  s.mode_machine = 5;
  s.tick = 123456;
  s.imu_state.quaternion = {1, 0, 0, 0};
  s.imu_state.gyroscope = {0.1f, 0.2f, 0.3f};
  s.imu_state.accelerometer = {0, 0, 9.81f};
  s.imu_state.rpy = {0.01f, 0.02f, 0.03f};
  s.imu_state.temperature = 40;
  for (int i = 0; i < 29; ++i) {
    auto& m = s.motor_state[i];
    m.mode = 1;
    m.q = static_cast<float>(0.05 * i);
    m.dq = static_cast<float>(0.5 - 0.02 * i);
    m.tau_est = static_cast<float>(2.0 - 0.1 * i);
    m.temperature = {static_cast<int16_t>(30 + i), static_cast<int16_t>(31 + i)};
    m.vol = 48.5f;
    m.sensor = {static_cast<uint32_t>(i), 0};
  }
  return s;
}

// The images follow the SDK's own struct formats (unitree_sdk2_python
// crc.py: '<2B2x' + 'B3x5fI' * 35 + '5I' and '<2I2B2xI' + '13fh2x' +
// 'B3x4f2hf7I' * 35 + '40B5I'); the expected CRCs were computed over
// struct.pack of those formats with the same field values.
TEST(UnitreeCrc, OverTheSdksStructImagesOfLowCmdAndLowState) {
  EXPECT_EQ(unitree::ImageWords(LowCmd{}).size() * 4, unitree::kLowCmdImageBytes);
  EXPECT_EQ(unitree::ImageWords(LowState{}).size() * 4, unitree::kLowStateImageBytes);
  EXPECT_EQ(unitree::ComputeCrc(VectorLowCmd()), 0xDC81AA6Du);
  EXPECT_EQ(unitree::ComputeCrc(VectorLowState()), 0x95CF9DD5u);
  // The crc field itself is not covered; every other field is.
  LowCmd cmd = VectorLowCmd();
  unitree::Seal(&cmd);
  EXPECT_TRUE(unitree::CrcValid(cmd));
  cmd.crc ^= 1;
  EXPECT_FALSE(unitree::CrcValid(cmd));
  cmd = VectorLowCmd();
  unitree::Seal(&cmd);
  cmd.reserve[3] = 1;
  EXPECT_FALSE(unitree::CrcValid(cmd));
  LowState s = VectorLowState();
  unitree::Seal(&s);
  s.wireless_remote[39] = 1;
  EXPECT_FALSE(unitree::CrcValid(s));
}

config::G1BridgeConfig BridgeConfig() {
  config::G1BridgeConfig c;
  c.set_interface("lo");
  return c;
}

constexpr int64_t kMs = 1000000;

// A sealed PD command to the default pose, stamped at `stamp_ns` / 1000
// (the tests' realtime clock is their monotonic one).
heft_lcm::robot_command_t Command(const RobotModel& robot, int64_t seq, int64_t stamp_ns = 0, float kp_scale = 1.0f) {
  const int n = robot.num_joints();
  heft_lcm::robot_command_t cmd;
  cmd.seq = seq;
  cmd.timestamp_us = stamp_ns / 1000;
  cmd.num_joints = n;
  cmd.q_des.assign(robot.default_pos().begin(), robot.default_pos().end());
  cmd.dq_des.assign(n, 0.0f);
  cmd.tau_ff.assign(n, 0.0f);
  cmd.kp.resize(n);
  cmd.kd.resize(n);
  for (int j = 0; j < n; ++j) {
    cmd.kp[j] = static_cast<float>(robot.kp()[j]) * kp_scale;
    cmd.kd[j] = static_cast<float>(robot.kd()[j]);
  }
  SealCommand(cmd);
  return cmd;
}

LowState SealedState(uint32_t tick, uint8_t mode_machine = 7) {
  LowState s = VectorLowState();
  s.tick = tick;
  s.mode_machine = mode_machine;
  unitree::Seal(&s);
  return s;
}

// Delivers `cmd` at `now_ns`, on a realtime clock equal to the monotonic one.
std::string Deliver(G1Bridge& bridge, const heft_lcm::robot_command_t& cmd, int64_t now_ns) {
  return bridge.OnCommand(cmd, now_ns, now_ns / 1000);
}

class G1BridgeLogic : public ::testing::Test {
 protected:
  std::shared_ptr<const RobotModel> robot = RobotModel::Load(testing::RobotSpec("g1"));
};

TEST_F(G1BridgeLogic, RefusesARobotThatIsNotAG1InMotorOrderAndAConfigWithoutAnInterface) {
  auto l7 = RobotModel::Load(testing::RobotSpec("l7"));
  EXPECT_THROW(G1Bridge(l7, BridgeConfig()), Error);
  config::G1BridgeConfig c = BridgeConfig();
  c.clear_interface();
  try {
    G1Bridge bridge(robot, c);
    FAIL() << "a config without an interface was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("field interface"), std::string::npos) << e.what();
  }
  c = BridgeConfig();
  c.set_mode_pr(2);
  EXPECT_THROW(G1Bridge(robot, c), Error);
}

TEST_F(G1BridgeLogic, SendsNothingBeforeACommandAndAStateThenTheCommandInMotorSlots) {
  G1Bridge bridge(robot, BridgeConfig());
  EXPECT_FALSE(bridge.NextLowCmd(0).has_value());
  EXPECT_EQ(Deliver(bridge, Command(*robot, 1), 0), "");
  EXPECT_FALSE(bridge.NextLowCmd(0).has_value()) << "no mode_machine to echo yet";
  heft_lcm::robot_state_t out;
  EXPECT_EQ(bridge.OnLowState(SealedState(10), 1 * kMs, 123, &out), "");
  EXPECT_EQ(out.num_joints, 29);
  EXPECT_FLOAT_EQ(out.q[3], 0.15f);
  EXPECT_EQ(out.timestamp_us, 123);
  const auto cmd = bridge.NextLowCmd(2 * kMs);
  ASSERT_TRUE(cmd.has_value());
  EXPECT_TRUE(unitree::CrcValid(*cmd));
  EXPECT_EQ(cmd->mode_machine, 7) << "echoed from the robot's LowState_";
  EXPECT_EQ(cmd->mode_pr, unitree::kModePr);
  for (int j = 0; j < 29; ++j) {
    EXPECT_EQ(cmd->motor_cmd[j].mode, 1);
    EXPECT_FLOAT_EQ(cmd->motor_cmd[j].q, static_cast<float>(robot->default_pos()[j]));
    EXPECT_FLOAT_EQ(cmd->motor_cmd[j].kp, static_cast<float>(robot->kp()[j]));
  }
  for (int j = 29; j < unitree::kMotorSlots; ++j) {
    EXPECT_EQ(cmd->motor_cmd[j].mode, 0);
    EXPECT_EQ(cmd->motor_cmd[j].kp, 0.0f);
    EXPECT_EQ(cmd->motor_cmd[j].kd, 0.0f);
  }
}

TEST_F(G1BridgeLogic, ACommandOlderThanTheTimeOutIsReplacedByDampingToTheNanosecond) {
  G1Bridge bridge(robot, BridgeConfig());
  heft_lcm::robot_state_t out;
  ASSERT_EQ(bridge.OnLowState(SealedState(10), 0, 0, &out), "");
  ASSERT_EQ(Deliver(bridge, Command(*robot, 1), 0), "");
  ASSERT_EQ(bridge.OnLowState(SealedState(20), 40 * kMs, 0, &out), "");
  auto live = bridge.NextLowCmd(50 * kMs);
  ASSERT_TRUE(live.has_value());
  EXPECT_GT(live->motor_cmd[0].kp, 0.0f) << "50 ms old is still fresh";
  auto stale = bridge.NextLowCmd(50 * kMs + 1);
  ASSERT_TRUE(stale.has_value());
  for (int j = 0; j < 29; ++j) {
    EXPECT_EQ(stale->motor_cmd[j].kp, 0.0f);
    EXPECT_FLOAT_EQ(stale->motor_cmd[j].kd, static_cast<float>(robot->kd()[j]));
    EXPECT_EQ(stale->motor_cmd[j].tau, 0.0f);
  }
  EXPECT_EQ(bridge.counters().watchdog_events, 1);
  bridge.NextLowCmd(60 * kMs);
  EXPECT_EQ(bridge.counters().watchdog_events, 1) << "one event per loss, not per send";
  EXPECT_EQ(bridge.counters().lowcmd_damping, 2);
  // A fresh command is followed again.
  ASSERT_EQ(Deliver(bridge, Command(*robot, 2, 70 * kMs), 70 * kMs), "");
  EXPECT_GT(bridge.NextLowCmd(70 * kMs)->motor_cmd[0].kp, 0.0f);
  // A robot whose state stops gets damping too (the gateway's rule,
  // repeated): the state is 40 ms old at 80 ms, 51 ms at 91 ms.
  ASSERT_EQ(Deliver(bridge, Command(*robot, 3, 90 * kMs), 90 * kMs), "");
  EXPECT_GT(bridge.NextLowCmd(90 * kMs)->motor_cmd[0].kp, 0.0f);
  EXPECT_EQ(bridge.NextLowCmd(91 * kMs)->motor_cmd[0].kp, 0.0f);
  EXPECT_EQ(bridge.counters().state_damping_events, 1) << "counted as the state's loss, not the command's";
  EXPECT_EQ(bridge.counters().watchdog_events, 1);
}

TEST_F(G1BridgeLogic, ACommandThatWaitedInAQueuePastTheTimeOutIsNotFollowed) {
  G1Bridge bridge(robot, BridgeConfig());
  heft_lcm::robot_state_t out;
  ASSERT_EQ(bridge.OnLowState(SealedState(10), 100 * kMs, 0, &out), "");
  // Stamped 60 ms before it is handled (a stalled bridge working through
  // its queue): rejected, and nothing is sent.
  EXPECT_NE(bridge.OnCommand(Command(*robot, 1, 40 * kMs), 100 * kMs, 100 * 1000).find("60.0 ms ago"),
            std::string::npos);
  EXPECT_NE(bridge.OnCommand(Command(*robot, 2, 200 * kMs), 100 * kMs, 100 * 1000).find("in the future"),
            std::string::npos);
  EXPECT_FALSE(bridge.NextLowCmd(100 * kMs).has_value());
  EXPECT_EQ(bridge.counters().commands_rejected_age, 2);
  EXPECT_EQ(bridge.OnCommand(Command(*robot, 3, 51 * kMs), 100 * kMs, 100 * 1000), "") << "49 ms old is fresh";
  // ... for 1 ms more: its 50 ms run from its stamp.
  EXPECT_GT(bridge.NextLowCmd(101 * kMs)->motor_cmd[0].kp, 0.0f);
  EXPECT_EQ(bridge.NextLowCmd(101 * kMs + 1)->motor_cmd[0].kp, 0.0f);
}

TEST_F(G1BridgeLogic, AnEStopIsForwardedEvenWithAJointPastItsRange) {
  G1Bridge bridge(robot, BridgeConfig());
  heft_lcm::robot_state_t out;
  ASSERT_EQ(bridge.OnLowState(SealedState(10), 0, 0, &out), "");
  ASSERT_EQ(Deliver(bridge, Command(*robot, 1), 0), "");
  // The gateway's damping: kp 0, q_des the measured angle, here a knee
  // pushed 0.05 rad past its upper limit.
  auto estop = Command(*robot, 2, 1 * kMs, 0.0f);
  estop.q_des[3] = static_cast<float>(robot->joint_upper()[3] + 0.05);
  SealCommand(estop);
  EXPECT_EQ(Deliver(bridge, estop, 1 * kMs), "");
  const auto cmd = bridge.NextLowCmd(1 * kMs);
  for (int j = 0; j < 29; ++j) EXPECT_EQ(cmd->motor_cmd[j].kp, 0.0f);
  // With kp > 0 the same angle is refused.
  auto pd = Command(*robot, 3, 2 * kMs);
  pd.q_des[3] = estop.q_des[3];
  SealCommand(pd);
  EXPECT_NE(Deliver(bridge, pd, 2 * kMs).find("q_des[3] (left_knee_joint)"), std::string::npos);
}

TEST_F(G1BridgeLogic, RejectsBadCommandsAndKeepsFollowingTheLastGoodOne) {
  G1Bridge bridge(robot, BridgeConfig());
  heft_lcm::robot_state_t out;
  ASSERT_EQ(bridge.OnLowState(SealedState(10), 0, 0, &out), "");
  ASSERT_EQ(Deliver(bridge, Command(*robot, 5), 0), "");
  auto bad_crc = Command(*robot, 6, 1 * kMs);
  bad_crc.crc ^= 1;
  EXPECT_NE(Deliver(bridge, bad_crc, 1 * kMs).find("bad CRC"), std::string::npos);
  auto out_of_range = Command(*robot, 7, 1 * kMs);
  out_of_range.q_des[3] = 3.0f;  // left knee
  SealCommand(out_of_range);
  EXPECT_NE(Deliver(bridge, out_of_range, 1 * kMs).find("q_des[3] (left_knee_joint)"), std::string::npos);
  auto nan = Command(*robot, 8, 1 * kMs);
  nan.kd[0] = std::numeric_limits<float>::quiet_NaN();
  SealCommand(nan);
  EXPECT_NE(Deliver(bridge, nan, 1 * kMs), "");
  EXPECT_NE(Deliver(bridge, Command(*robot, 4, 1 * kMs), 1 * kMs).find("not after seq 5"), std::string::npos);
  EXPECT_EQ(bridge.counters().commands_rejected_crc, 1);
  EXPECT_EQ(bridge.counters().commands_rejected_invalid, 2);
  EXPECT_EQ(bridge.counters().commands_rejected_stale, 1);
  // None of them replaced seq 5, and none of them made it fresher.
  EXPECT_GT(bridge.NextLowCmd(50 * kMs)->motor_cmd[0].kp, 0.0f);
  EXPECT_EQ(bridge.NextLowCmd(51 * kMs)->motor_cmd[0].kp, 0.0f);
  // After the time-out a lower seq is a restarted gateway.
  EXPECT_EQ(Deliver(bridge, Command(*robot, 1, 60 * kMs), 60 * kMs), "");
}

TEST_F(G1BridgeLogic, PublishesNoStateFromABadCrcANanAStaleTickOrAnotherRobotsMotorSlots) {
  G1Bridge bridge(robot, BridgeConfig());
  heft_lcm::robot_state_t out;
  ASSERT_EQ(bridge.OnLowState(SealedState(100), 0, 0, &out), "");
  LowState bad = SealedState(102);
  bad.crc ^= 0x10;
  EXPECT_NE(bridge.OnLowState(bad, 1 * kMs, 0, &out).find("bad CRC"), std::string::npos);
  LowState nan = VectorLowState();
  nan.tick = 104;
  nan.motor_state[7].dq = std::numeric_limits<float>::quiet_NaN();
  unitree::Seal(&nan);
  EXPECT_NE(bridge.OnLowState(nan, 1 * kMs, 0, &out).find("motor_state[7] (right_hip_roll_joint)"),
            std::string::npos);
  LowState extra = VectorLowState();  // a robot with more motors
  extra.tick = 106;
  extra.motor_state[31].q = 0.2f;
  extra.motor_state[31].temperature = {35, 35};
  unitree::Seal(&extra);
  EXPECT_NE(bridge.OnLowState(extra, 1 * kMs, 0, &out).find("has 29 motors"), std::string::npos);
  LowState fewer = VectorLowState();  // a 23-DoF G1: no wrist motors
  fewer.tick = 108;
  fewer.motor_state[20] = unitree::MotorState{};
  unitree::Seal(&fewer);
  EXPECT_NE(bridge.OnLowState(fewer, 1 * kMs, 0, &out).find("motor_state[20] (left_wrist_pitch_joint)"),
            std::string::npos);
  EXPECT_NE(bridge.OnLowState(SealedState(100), 2 * kMs, 0, &out).find("not after tick 100"), std::string::npos);
  EXPECT_EQ(bridge.counters().states_rejected_crc, 1);
  EXPECT_EQ(bridge.counters().states_rejected_invalid, 1);
  EXPECT_EQ(bridge.counters().states_rejected_motors, 2);
  EXPECT_EQ(bridge.counters().states_rejected_tick, 1);
  EXPECT_EQ(bridge.counters().states_published, 1);
  // States stop: one time-out; then a lower tick is a restarted robot.
  bridge.CheckStateTimeout(50 * kMs);
  EXPECT_EQ(bridge.counters().state_timeouts, 0);
  bridge.CheckStateTimeout(51 * kMs);
  bridge.CheckStateTimeout(52 * kMs);
  EXPECT_EQ(bridge.counters().state_timeouts, 1);
  EXPECT_EQ(bridge.OnLowState(SealedState(2), 60 * kMs, 0, &out), "");
  // The same tick again is never a restart, even after a time-out (a
  // frozen robot replaying its last state).
  EXPECT_NE(bridge.OnLowState(SealedState(2), 200 * kMs, 0, &out).find("not after tick 2"), std::string::npos);
  EXPECT_EQ(bridge.OnLowState(SealedState(3), 200 * kMs, 0, &out), "");
  // Finite but out of range (a quaternion that is not unit): dropped, and
  // it does not keep the state live.
  LowState tilted = VectorLowState();
  tilted.tick = 5;
  tilted.imu_state.quaternion = {0.5f, 0, 0, 0};
  unitree::Seal(&tilted);
  EXPECT_NE(bridge.OnLowState(tilted, 240 * kMs, 0, &out).find("imu_quat"), std::string::npos);
  EXPECT_TRUE(bridge.state_live(250 * kMs)) << "the state of 200 ms is live until 250 ms";
  EXPECT_FALSE(bridge.state_live(251 * kMs)) << "the dropped state of 240 ms did not refresh it";
}

TEST(UnitreeDds, LowCmdAndLowStateCrossLoopbackFieldForField) {
  unitree::DdsOptions options;
  options.domain_id = 57;  // kept apart from the robot's domain 0 and the DDS tests' 40-56
  options.interface_name = "lo";
  options.peers = {"127.0.0.1"};
  unitree::LowLevelEndpoint controller(options, unitree::LowLevelRole::kController);
  unitree::LowLevelEndpoint robot(options, unitree::LowLevelRole::kRobot);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while ((controller.matched_readers() < 1 || robot.matched_readers() < 1 || controller.matched_writers() < 1 ||
          robot.matched_writers() < 1) &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_GE(controller.matched_readers(), 1);
  ASSERT_GE(robot.matched_readers(), 1);
  LowCmd cmd = VectorLowCmd();
  cmd.reserve = {1, 2, 3, 4};
  unitree::Seal(&cmd);
  controller.Write(cmd);
  std::vector<LowCmd> cmds;
  while (cmds.empty() && std::chrono::steady_clock::now() < deadline) {
    robot.WaitForData(0.1);
    robot.TakeCommands(&cmds);
  }
  ASSERT_EQ(cmds.size(), 1u);
  EXPECT_EQ(unitree::ImageWords(cmds[0]), unitree::ImageWords(cmd));
  EXPECT_TRUE(unitree::CrcValid(cmds[0]));
  LowState state = VectorLowState();
  unitree::Seal(&state);
  robot.Write(state);
  std::vector<LowState> states;
  while (states.empty() && std::chrono::steady_clock::now() < deadline) {
    controller.WaitForData(0.1);
    controller.TakeStates(&states);
  }
  ASSERT_EQ(states.size(), 1u);
  EXPECT_EQ(unitree::ImageWords(states[0]), unitree::ImageWords(state));
  EXPECT_THROW(controller.Write(state), Error) << "the controller side does not write LowState_";
  EXPECT_THROW(robot.TakeStates(&states), Error);
}

TEST(UnitreeDds, RefusesOptionsWithoutAnInterface) {
  unitree::DdsOptions options;
  try {
    unitree::LowLevelEndpoint endpoint(options, unitree::LowLevelRole::kController);
    FAIL() << "no interface was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("field interface"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace heft

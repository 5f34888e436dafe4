// The LCM adapter and the heft_lcm messages over memq:// (in process, no
// network).
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <csignal>
#include <pthread.h>
#include <thread>
#include <chrono>
#include <gtest/gtest.h>

#include "heft/transport/lcm_channels.h"
#include "heft/transport/lcm_endpoint.h"
#include "heft/transport/lcm_messages.h"

namespace heft {
namespace {

heft_lcm::robot_command_t MakeCommand(int n) {
  heft_lcm::robot_command_t cmd;
  cmd.seq = 7;
  cmd.timestamp_us = 1700000000000000;
  cmd.num_joints = n;
  for (int j = 0; j < n; ++j) {
    cmd.q_des.push_back(0.1f * j);
    cmd.dq_des.push_back(0.0f);
    cmd.kp.push_back(100.0f);
    cmd.kd.push_back(5.0f);
    cmd.tau_ff.push_back(-0.5f);
  }
  cmd.crc = 0;
  return cmd;
}

heft_lcm::vr_frame_t MakeVrFrame() {
  heft_lcm::vr_frame_t f;
  f.timestamp_us = 123;
  f.seq = 4;
  f.source = heft_lcm::vr_frame_t::SOURCE_TRACKERS;
  f.names = {"head", "left_hand", "right_hand"};
  f.num_points = 3;
  f.position = {{0, 0, 1.6}, {0.3, 0.2, 1.0}, {0.3, -0.2, 1.0}};
  f.orientation = {{1, 0, 0, 0}, {0, 0, 0, 0}, {0.5, 0.5, 0.5, 0.5}};
  return f;
}

heft_lcm::robot_state_t MakeState(int n) {
  heft_lcm::robot_state_t s;
  s.tick = 1;
  s.timestamp_us = 2;
  s.num_joints = n;
  s.q.assign(n, 0.1f);
  s.dq.assign(n, 0.0f);
  s.tau_est.assign(n, 1.0f);
  const float quat[4] = {1, 0, 0, 0}, gyro[3] = {0, 0, 0}, acc[3] = {0, 0, 9.81f};
  std::copy(quat, quat + 4, s.imu_quat);
  std::copy(gyro, gyro + 3, s.imu_gyro);
  std::copy(acc, acc + 3, s.imu_acc);
  return s;
}

TEST(LcmMessages, RobotCommandRoundTripsThroughTheEncoding) {
  heft_lcm::robot_command_t cmd = MakeCommand(29);
  SealCommand(cmd);
  const std::vector<uint8_t> bytes = EncodeLcm(cmd);
  heft_lcm::robot_command_t back;
  ASSERT_TRUE(DecodeLcm(bytes.data(), bytes.size(), &back));
  EXPECT_EQ(back.seq, 7);
  EXPECT_EQ(back.num_joints, 29);
  EXPECT_EQ(back.q_des, cmd.q_des);
  EXPECT_EQ(back.tau_ff, cmd.tau_ff);
  EXPECT_EQ(back.crc, cmd.crc);
  EXPECT_TRUE(CommandCrcValid(back));
}

TEST(LcmMessages, VrFrameRoundTripsThroughTheEncoding) {
  const heft_lcm::vr_frame_t f = MakeVrFrame();
  const std::vector<uint8_t> bytes = EncodeLcm(f);
  heft_lcm::vr_frame_t back;
  ASSERT_TRUE(DecodeLcm(bytes.data(), bytes.size(), &back));
  EXPECT_EQ(back.names, f.names);
  EXPECT_EQ(back.position, f.position);
  EXPECT_EQ(back.orientation, f.orientation);
  EXPECT_EQ(ValidateVrFrame(back), "");
}

TEST(LcmMessages, SealedCommandIsValidAndAnyFlippedBitIsNot) {
  heft_lcm::robot_command_t cmd = MakeCommand(29);
  SealCommand(cmd);
  ASSERT_TRUE(CommandCrcValid(cmd));
  EXPECT_GE(cmd.crc, 0);
  EXPECT_LE(cmd.crc, int64_t{0xffffffff});
  // Flip one bit of every byte of the encoding in turn: each decoded
  // command either fails to decode or fails the CRC.
  const std::vector<uint8_t> bytes = EncodeLcm(cmd);
  int decoded = 0;
  for (size_t i = 0; i < bytes.size(); ++i) {
    std::vector<uint8_t> bad = bytes;
    bad[i] ^= 0x10;
    heft_lcm::robot_command_t back;
    if (!DecodeLcm(bad.data(), bad.size(), &back)) continue;
    ++decoded;
    EXPECT_FALSE(CommandCrcValid(back)) << "flipped byte " << i;
  }
  EXPECT_GT(decoded, 0);
  // The sealed CRC is over the encoding with crc = 0: reseal gives the same.
  heft_lcm::robot_command_t again = cmd;
  SealCommand(again);
  EXPECT_EQ(again.crc, cmd.crc);
  cmd.q_des[3] += 1e-3f;
  EXPECT_FALSE(CommandCrcValid(cmd));
}

TEST(LcmMessages, CommandWithMismatchedArraysIsNotCrcValid) {
  heft_lcm::robot_command_t cmd = MakeCommand(4);
  SealCommand(cmd);
  cmd.kd.pop_back();
  EXPECT_FALSE(CommandCrcValid(cmd));
}

TEST(LcmMessages, ValidationNamesFieldIndexAndValue) {
  heft_lcm::robot_command_t cmd = MakeCommand(29);
  EXPECT_EQ(ValidateRobotCommand(cmd, 29), "");
  EXPECT_EQ(ValidateRobotCommand(cmd, 12), "num_joints = 29: expected 12");
  cmd.q_des[5] = std::nanf("");
  EXPECT_EQ(ValidateRobotCommand(cmd, 29), "q_des[5] = nan: not finite");
  cmd = MakeCommand(29);
  cmd.kp[2] = -1.0f;
  EXPECT_EQ(ValidateRobotCommand(cmd, 29), "kp[2] = -1: negative");
  cmd = MakeCommand(29);
  cmd.tau_ff.resize(28);
  EXPECT_EQ(ValidateRobotCommand(cmd, 29), "tau_ff: 28 elements, num_joints = 29");

  heft_lcm::vr_frame_t f = MakeVrFrame();
  f.position[2][1] = 153.5;
  EXPECT_EQ(ValidateVrFrame(f), "position[2][1] ('right_hand') = 153.5: |value| > 100 m");
  f = MakeVrFrame();
  f.orientation[0] = {1, 1, 0, 0};
  EXPECT_NE(ValidateVrFrame(f).find("orientation[0] ('head') = [1, 1, 0, 0]: norm 1.414214"), std::string::npos)
      << ValidateVrFrame(f);
  f = MakeVrFrame();
  f.num_points = 4;
  EXPECT_EQ(ValidateVrFrame(f), "names: 3 elements, num_points = 4");
  f = MakeVrFrame();
  f.position[1][0] = INFINITY;
  EXPECT_EQ(ValidateVrFrame(f), "position[1][0] ('left_hand') = inf: not finite");
  f = MakeVrFrame();
  f.names[2] = "head";
  EXPECT_EQ(ValidateVrFrame(f), "names[2] = 'head': duplicate of names[0]");

  heft_lcm::robot_state_t s = MakeState(29);
  EXPECT_EQ(ValidateRobotState(s, 29), "");
  s.dq[28] = std::nanf("");
  EXPECT_EQ(ValidateRobotState(s, 29), "dq[28] = nan: not finite");
  s = MakeState(29);
  s.imu_quat[0] = 0.5f;
  EXPECT_NE(ValidateRobotState(s, 29).find("imu_quat = [0.5, 0, 0, 0]: norm 0.5"), std::string::npos);
  EXPECT_EQ(ValidateRobotState(MakeState(29), 23), "num_joints = 29: expected 23");
}

// Every kind of field name the checks build, each message in full (they are
// formatted only when a check fails).
TEST(LcmMessages, EveryFieldKindNamesItselfInFull) {
  heft_lcm::vr_frame_t f = MakeVrFrame();
  f.orientation[1][2] = 1.5f;
  EXPECT_EQ(ValidateVrFrame(f), "orientation[1] ('left_hand')[2] = 1.5: |value| > 1.01 ");
  f = MakeVrFrame();
  f.orientation[0] = {1, 1, 0, 0};
  EXPECT_EQ(ValidateVrFrame(f), "orientation[0] ('head') = [1, 1, 0, 0]: norm 1.414214, expected 1");
  f = MakeVrFrame();
  f.position[1].resize(2);
  EXPECT_EQ(ValidateVrFrame(f), "position[1]: 2 elements, 3 = 3");
  f = MakeVrFrame();
  f.orientation[2].resize(5);
  EXPECT_EQ(ValidateVrFrame(f), "orientation[2]: 5 elements, 4 = 4");
  f = MakeVrFrame();
  f.names[1] = "";
  EXPECT_EQ(ValidateVrFrame(f), "names[1] is empty");

  heft_lcm::robot_state_t s = MakeState(29);
  s.imu_gyro[2] = 250.0f;
  EXPECT_EQ(ValidateRobotState(s, 29), "imu_gyro[2] = 250: |value| > 100 rad/s");
  s = MakeState(29);
  s.imu_acc[0] = -std::numeric_limits<float>::infinity();
  EXPECT_EQ(ValidateRobotState(s, 29), "imu_acc[0] = -inf: not finite");
  s = MakeState(29);
  s.imu_quat[3] = 2.0f;
  EXPECT_EQ(ValidateRobotState(s, 29), "imu_quat[3] = 2: |value| > 1.01 ");
  s = MakeState(29);
  s.q[7] = 20.0f;
  EXPECT_EQ(ValidateRobotState(s, 29), "q[7] = 20: |value| > 12.566370614359172 rad");

  heft_lcm::robot_command_t cmd = MakeCommand(29);
  cmd.kd[4] = 2e5f;
  EXPECT_EQ(ValidateRobotCommand(cmd, 29), "kd[4] = 200000: |value| > 100000 ");
  cmd = MakeCommand(29);
  cmd.kp.resize(30);
  EXPECT_EQ(ValidateRobotCommand(cmd, 29), "kp: 30 elements, num_joints = 29");
}

TEST(LcmMessages, DecodeRejectsTruncatedForeignAndOversizedBytes) {
  heft_lcm::robot_command_t cmd = MakeCommand(29);
  SealCommand(cmd);
  std::vector<uint8_t> bytes = EncodeLcm(cmd);
  heft_lcm::robot_command_t back;
  EXPECT_FALSE(DecodeLcm(bytes.data(), bytes.size() - 1, &back));
  std::vector<uint8_t> longer = bytes;
  longer.push_back(0);
  EXPECT_FALSE(DecodeLcm(longer.data(), longer.size(), &back));
  // A vr_frame_t is not a robot_command_t (type hash).
  const std::vector<uint8_t> vr = EncodeLcm(MakeVrFrame());
  EXPECT_FALSE(DecodeLcm(vr.data(), vr.size(), &back));
  // A huge or negative count fails before any allocation.
  for (uint8_t b : {uint8_t{0x7f}, uint8_t{0xff}}) {
    std::vector<uint8_t> bad = bytes;
    bad[LcmCountOffset<heft_lcm::robot_command_t>::value] = b;
    EXPECT_FALSE(DecodeLcm(bad.data(), bad.size(), &back));
  }
  // A string length past the end.
  std::vector<uint8_t> bad_vr = vr;
  bad_vr[LcmCountOffset<heft_lcm::vr_frame_t>::value + 4] = 0x7f;
  heft_lcm::vr_frame_t vr_back;
  EXPECT_FALSE(DecodeLcm(bad_vr.data(), bad_vr.size(), &vr_back));
}

TEST(LcmEndpoint, MemqDeliversTypedMessagesInProcess) {
  LcmEndpoint ep("memq://");
  std::vector<heft_lcm::robot_state_t> got;
  ep.Subscribe<heft_lcm::robot_state_t>(lcm_channels::kRobotState,
                                        [&](const std::string& ch, const heft_lcm::robot_state_t& s) {
                                          EXPECT_EQ(ch, lcm_channels::kRobotState);
                                          got.push_back(s);
                                        });
  for (int i = 0; i < 3; ++i) {
    heft_lcm::robot_state_t s = MakeState(29);
    s.tick = i;
    ASSERT_TRUE(ep.Publish(lcm_channels::kRobotState, s));
  }
  EXPECT_EQ(ep.HandleAvailable(), 3);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[2].tick, 2);
  EXPECT_EQ(got[1].q, MakeState(29).q);
  EXPECT_EQ(ep.counters().published, 3);
  EXPECT_EQ(ep.counters().received, 3);
  EXPECT_EQ(ep.HandleFor(0.01), 0);
}

TEST(LcmEndpoint, UndecodableBytesAreCountedAndDropped) {
  LcmEndpoint ep("memq://");
  int handled = 0;
  ep.Subscribe<heft_lcm::robot_command_t>(lcm_channels::kRobotCommand,
                                          [&](const std::string&, const heft_lcm::robot_command_t&) { ++handled; });
  const uint8_t junk[5] = {1, 2, 3, 4, 5};
  ASSERT_TRUE(ep.PublishBytes(lcm_channels::kRobotCommand, junk, sizeof(junk)));
  ASSERT_TRUE(ep.Publish(lcm_channels::kRobotCommand, MakeVrFrame()));  // wrong type
  heft_lcm::robot_command_t cmd = MakeCommand(29);
  SealCommand(cmd);
  ASSERT_TRUE(ep.Publish(lcm_channels::kRobotCommand, cmd));
  EXPECT_EQ(ep.HandleAvailable(), 3);
  EXPECT_EQ(handled, 1);
  EXPECT_EQ(ep.counters().decode_failures, 2);
}

TEST(LcmEndpoint, HandlerExceptionsAreCountedNotPropagated) {
  LcmEndpoint ep("memq://");
  ep.Subscribe<heft_lcm::mode_request_t>(lcm_channels::kModeRequest,
                                         [&](const std::string&, const heft_lcm::mode_request_t&) {
                                           throw std::runtime_error("boom");
                                         });
  heft_lcm::mode_request_t req{};
  req.source = "test";
  ASSERT_TRUE(ep.Publish(lcm_channels::kModeRequest, req));
  EXPECT_NO_THROW(ep.HandleAvailable());
  EXPECT_EQ(ep.counters().handler_errors, 1);
}

void IgnoreSignal(int) {}

// A stopped and continued process (SIGSTOP, SIGCONT) or any handled signal
// interrupts LCM's select(): that is "nothing handled", not a failure (the
// G1 bridge's process test found teleop_gateway exiting on it).
TEST(LcmEndpoint, ASignalDuringTheWaitIsNotAnError) {
  struct sigaction action {};
  action.sa_handler = IgnoreSignal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = 0;  // no SA_RESTART: select() returns EINTR
  struct sigaction previous {};
  ASSERT_EQ(sigaction(SIGUSR1, &action, &previous), 0);
  LcmEndpoint ep("memq://");
  const pthread_t waiter = pthread_self();
  std::thread poker([waiter] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    pthread_kill(waiter, SIGUSR1);
  });
  int rc = -1;
  EXPECT_NO_THROW(rc = ep.HandleFor(2.0));
  EXPECT_EQ(rc, 0);
  poker.join();
  sigaction(SIGUSR1, &previous, nullptr);
}

TEST(LcmEndpoint, BadUrlThrowsNamingIt) {
  try {
    LcmEndpoint ep("nosuchprovider://x");
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nosuchprovider://x"), std::string::npos);
  }
}

}  // namespace
}  // namespace heft

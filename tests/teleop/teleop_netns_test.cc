// `heft robot sim` and `heft vr replay` as processes over LCM UDP multicast,
// inside this binary's own network namespace: main() re-execs the binary
// under `unshare -n` with lo up and a 224.0.0.0/4 route on lo, so nothing
// joins a multicast group on the external interface or leaves the host.
#include <sys/types.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "fmt/format.h"
#include "heft/cluster/process.h"
#include "heft/common/math.h"
#include "heft/common/netns.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/eval/metrics.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/procedural.h"
#include "heft/motion/reconstruction.h"
#include "heft/motion/vr_artifacts.h"
#include "heft/teleop/gateway.h"
#include "heft/teleop/vr_stream.h"
#include "heft/transport/lcm_endpoint.h"
#include "tests/testing/process_logs.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

namespace fs = std::filesystem;
constexpr const char* kInsideEnv = "HEFT_LCM_NETNS";
std::string g_skip_reason;

using testing::PumpUntil;
using testing::ReadAll;
using testing::SummaryLine;

double Seconds(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// configs/teleop/l7.textproto with the stale-input limits widened to 1 s:
// these tests share two cores with builds and browsers, where a process
// can stall for a quarter of a second (seen in CI); the limits themselves
// are tested to the tick in gateway_test.cc.
std::string TolerantTeleopConfig(const testing::TempDir& dir) {
  const std::string path = dir.File("teleop.textproto");
  std::ofstream(path) << "robot: \"l7\"\npolicy: \"builtin:reference\"\n"
                      << "stale_state_ms: 1000\nstale_vr_ms: 1000\nmax_vr_frame_age_ms: 2000\n";
  return path;
}

// Sim truths (one per POLICY sample, with the reference frame the gateway
// was at) against `reference`: heft/eval's metrics (e_XY is the final
// horizontal root error) and, in *rel_mpjpe, the root-relative MPJPE (each
// keypoint in its own root frame: the limbs).
EvalMetrics ScoreTruths(const std::vector<heft_lcm::sim_truth_t>& truths, const std::vector<int64_t>& truth_seq,
                        const Clip& reference, int nk, double* rel_mpjpe) {
  RolloutTrace trace;
  trace.motion = reference.name;
  trace.num_keypoints = nk;
  trace.horizon = static_cast<int>(truths.size()) - 1;
  trace.completed = true;
  double rel_error_sum = 0;
  for (size_t i = 0; i < truths.size(); ++i) {
    const auto& t = truths[i];
    const FrameView r = ClipFrame(reference, static_cast<int>(truth_seq[i]));
    const Quat q(t.base_quat[0], t.base_quat[1], t.base_quat[2], t.base_quat[3]);
    const Vec3 w_world = q * Vec3(t.base_ang_vel_body[0], t.base_ang_vel_body[1], t.base_ang_vel_body[2]);
    std::vector<double> kp(3 * nk);
    for (int k = 0; k < nk; ++k) {
      for (int c = 0; c < 3; ++c) kp[3 * k + c] = t.body_pos[k][c];
    }
    trace.AddFrame(t.base_pos, t.base_quat, t.base_lin_vel_world, w_world.data(), kp.data(), r.root_pos, r.root_quat,
                   r.root_lin_vel, r.root_ang_vel, r.body_pos);
    const Quat qr = QuatFromWxyz(r.root_quat);
    for (int k = 0; k < nk; ++k) {
      const Vec3 x = q.conjugate() * (Vec3(kp[3 * k], kp[3 * k + 1], kp[3 * k + 2]) - Vec3From(t.base_pos));
      const Vec3 xr = qr.conjugate() * (Vec3From(r.body_pos + 3 * k) - Vec3From(r.root_pos));
      rel_error_sum += (x - xr).norm();
    }
  }
  *rel_mpjpe = truths.empty() ? 0.0 : rel_error_sum / (static_cast<double>(truths.size()) * nk);
  return ComputeMetrics({trace});
}

class TeleopNetns : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!g_skip_reason.empty()) GTEST_SKIP() << g_skip_reason;
  }
};

TEST_F(TeleopNetns, OnlyLoopbackExistsInTheNamespace) {
  // Ask netlink (namespace-aware; /sys/class/net still shows the host's).
  FILE* p = popen("ip -o link show | cut -d: -f2", "r");
  ASSERT_NE(p, nullptr);
  std::vector<std::string> links;
  char buf[256];
  while (std::fgets(buf, sizeof(buf), p) != nullptr) {
    std::istringstream line(buf);
    std::string name;
    if (line >> name) links.push_back(name);
  }
  pclose(p);
  EXPECT_EQ(links, std::vector<std::string>{"lo"});
}

// `heft robot sim --robot <name>` on its band for 1 s, then free, held by a
// stand-mode PD from this test.
void RobotSimStreamsStateHoldsPoseUnderPdAndDropsBadCommands(const std::string& robot_name) {
  auto robot = RobotModel::Load(testing::RobotSpec(robot_name));
  const int nq = robot->num_joints();
  testing::TempDir dir;
  LcmEndpoint lcm;  // the default udpm URL, on lo in this namespace
  std::vector<int64_t> ticks;
  std::vector<std::chrono::steady_clock::time_point> arrivals;
  std::vector<heft_lcm::sim_truth_t> truths;
  std::string state_error;
  lcm.Subscribe<heft_lcm::robot_state_t>(lcm_channels::kRobotState,
                                         [&](const std::string&, const heft_lcm::robot_state_t& s) {
                                           if (state_error.empty()) state_error = ValidateRobotState(s, nq);
                                           ticks.push_back(s.tick);
                                           arrivals.push_back(std::chrono::steady_clock::now());
                                         });
  lcm.Subscribe<heft_lcm::sim_truth_t>(lcm_channels::kSimTruth,
                                       [&](const std::string&, const heft_lcm::sim_truth_t& t) { truths.push_back(t); });

  auto sim = cluster::ChildProcess::Spawn({cluster::ServiceBinary("heft"), "robot", "sim", "--robot", robot_name,
                                           "--gantry-s", "1", "--duration", "4"},
                                          dir.File("sim.log"));
  // Stand-mode PD holding the init pose, sent on every other state message.
  heft_lcm::robot_command_t hold;
  hold.num_joints = nq;
  for (int j = 0; j < nq; ++j) {
    hold.q_des.push_back(static_cast<float>(robot->init_pos()[j]));
    hold.dq_des.push_back(0.0f);
    hold.kp.push_back(static_cast<float>(robot->kp()[j] * robot->spec().standby_kp_scale()));
    hold.kd.push_back(static_cast<float>(robot->kd()[j] * robot->spec().standby_kd_scale()));
    hold.tau_ff.push_back(0.0f);
  }
  int64_t seq = 0;
  bool sent_bad = false;
  size_t seen = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (sim.running() && std::chrono::steady_clock::now() < deadline) {
    lcm.HandleFor(0.005);
    for (; seen < ticks.size(); ++seen) {
      if (ticks[seen] % 2 != 0) continue;
      hold.seq = seq++;
      hold.timestamp_us = RealtimeNowUs();
      SealCommand(hold);
      lcm.Publish(lcm_channels::kRobotCommand, hold);
      if (!sent_bad && ticks[seen] >= 1500) {
        // One corrupted CRC and one sealed command with the wrong num_joints.
        sent_bad = true;
        heft_lcm::robot_command_t bad = hold;
        bad.crc ^= 0x1;
        lcm.Publish(lcm_channels::kRobotCommand, bad);
        heft_lcm::robot_command_t short_cmd = hold;
        short_cmd.num_joints = 12;
        for (auto* v : {&short_cmd.q_des, &short_cmd.dq_des, &short_cmd.kp, &short_cmd.kd, &short_cmd.tau_ff}) {
          v->resize(12);
        }
        SealCommand(short_cmd);
        lcm.Publish(lcm_channels::kRobotCommand, short_cmd);
        // A sealed, valid command from the past (a reordered datagram).
        heft_lcm::robot_command_t old_cmd = hold;
        old_cmd.seq = hold.seq - 5;
        SealCommand(old_cmd);
        lcm.Publish(lcm_channels::kRobotCommand, old_cmd);
      }
    }
  }
  ASSERT_TRUE(sim.Wait(10)) << ReadAll(sim.log_path());
  ASSERT_EQ(sim.exit_code(), 0) << ReadAll(sim.log_path());
  lcm.HandleAvailable();
  const std::string log = ReadAll(sim.log_path());

  // State: valid, ticks strictly increasing, none lost, about 500 per second.
  EXPECT_EQ(state_error, "");
  ASSERT_GT(ticks.size(), 1000u) << log;
  for (size_t i = 1; i < ticks.size(); ++i) ASSERT_GT(ticks[i], ticks[i - 1]) << "at " << i;
  const int64_t span = ticks.back() - ticks.front();
  EXPECT_GE(static_cast<double>(ticks.size()), 0.98 * (span + 1));
  const double rate_hz = span / Seconds(arrivals.front(), arrivals.back());
  EXPECT_GT(rate_hz, 300.0);
  EXPECT_LT(rate_hz, 700.0);

  // The band holds the pelvis still (an explicit band damper diverged on
  // G1 within 0.04 s), and the robot stays up after the gantry lets go
  // (sim_truth_t at 50 Hz).
  ASSERT_GT(truths.size(), 150u);
  double min_height = 1e9, max_band_rate = 0, max_band_offset = 0;
  int band_truths = 0;
  for (const auto& t : truths) {
    EXPECT_EQ(t.num_bodies, robot->num_keypoints());
    if (t.tick < 500) {
      ++band_truths;
      for (double w : t.base_ang_vel_body) max_band_rate = std::max(max_band_rate, std::isfinite(w) ? std::abs(w) : 1e9);
      const double dz = t.base_pos[2] - truths.front().base_pos[2];
      max_band_offset = std::max(max_band_offset, std::isfinite(dz) ? std::abs(dz) : 1e9);
    }
    if (t.tick > 600) min_height = std::min(min_height, t.base_pos[2]);
  }
  EXPECT_GT(band_truths, 30) << "sim truth while on the band";
  EXPECT_LT(max_band_rate, 2.0) << "rad/s on the band\n" << log;
  EXPECT_LT(max_band_offset, 0.05) << "m the pelvis moved on the band\n" << log;
  EXPECT_EQ(log.find("unstable"), std::string::npos) << log;
  EXPECT_GT(min_height, 0.9 * robot->spec().standing_root_height_m()) << log;

  // The exit summary counts the two bad commands as dropped.
  auto summary = SummaryLine(sim.log_path(), "robot sim: ");
  ASSERT_FALSE(summary.empty()) << log;
  EXPECT_EQ(summary["steps"], "2000");
  EXPECT_EQ(summary["dropped_crc"], "1") << log;
  EXPECT_EQ(summary["dropped_num_joints"], "1") << log;
  EXPECT_EQ(summary["dropped_stale"], "1") << log;
  EXPECT_EQ(summary["dropped_invalid"], "0");
  EXPECT_GT(std::stoll(summary["commands_applied"]), 500);
  EXPECT_NE(log.find("bad CRC"), std::string::npos);
}

TEST_F(TeleopNetns, RobotSimStreamsStateHoldsPoseUnderPdAndDropsBadCommandsL7) {
  RobotSimStreamsStateHoldsPoseUnderPdAndDropsBadCommands("l7");
}

TEST_F(TeleopNetns, RobotSimStreamsStateHoldsPoseUnderPdAndDropsBadCommandsG1) {
  RobotSimStreamsStateHoldsPoseUnderPdAndDropsBadCommands("g1");
}

TEST_F(TeleopNetns, RobotSimFallsBackToDampingWhenCommandsStop) {
  auto robot = RobotModel::Load(testing::RobotSpec("g1"));
  testing::TempDir dir;
  LcmEndpoint lcm;
  heft_lcm::robot_command_t hold;
  hold.num_joints = robot->num_joints();
  for (int j = 0; j < robot->num_joints(); ++j) {
    hold.q_des.push_back(static_cast<float>(robot->init_pos()[j]));
    hold.dq_des.push_back(0.0f);
    hold.kp.push_back(static_cast<float>(robot->kp()[j] * robot->spec().standby_kp_scale()));
    hold.kd.push_back(static_cast<float>(robot->kd()[j] * robot->spec().standby_kd_scale()));
    hold.tau_ff.push_back(0.0f);
  }
  int states = 0;
  lcm.Subscribe<heft_lcm::robot_state_t>(lcm_channels::kRobotState,
                                         [&](const std::string&, const heft_lcm::robot_state_t& s) {
                                           // Commands for the first 0.5 s of ticks only.
                                           if (++states % 5 == 0 && s.tick < 250) {
                                             hold.seq = s.tick;
                                             SealCommand(hold);
                                             lcm.Publish(lcm_channels::kRobotCommand, hold);
                                           }
                                         });
  auto sim = cluster::ChildProcess::Spawn({cluster::ServiceBinary("heft"), "robot", "sim", "--robot", "g1",
                                           "--gantry-s", "2", "--duration", "1.5", "--command-timeout-ms", "50"},
                                          dir.File("sim.log"));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (sim.running() && std::chrono::steady_clock::now() < deadline) lcm.HandleFor(0.005);
  ASSERT_TRUE(sim.Wait(10));
  auto summary = SummaryLine(sim.log_path(), "robot sim: ");
  const std::string log = ReadAll(sim.log_path());
  // At least the one when the commands stop; on a loaded machine a late
  // command in the first 0.5 s can trip it once more, and it recovers.
  EXPECT_GE(std::stoll(summary["watchdog_events"]), 1) << log;
  EXPECT_LE(std::stoll(summary["watchdog_events"]), 3) << log;  // not flapping
  EXPECT_GT(std::stoll(summary["damping_steps"]), 400) << log;
  EXPECT_GE(std::stoll(summary["commands_applied"]), 25) << log;  // PD while the commands came (~50 sent)
  // It ends in damping: the last watchdog event comes after the last time commands went live.
  ASSERT_NE(log.rfind("damping only"), std::string::npos) << log;
  EXPECT_GT(log.rfind("damping only"), log.rfind("commands live")) << log;
}

TEST_F(TeleopNetns, VrReplaySendsClipFramesAtTheClipRate) {
  auto robot = RobotModel::Load(testing::RobotSpec("l7"));
  testing::TempDir dir;
  const Clip clip = MakeSquatSwayClip(*robot, 1.0);  // 51 frames, 50 Hz
  {
    MotionLibraryWriter writer(dir.File("lib"), robot->name(), robot->joint_names(), robot->keypoint_names(),
                               clip.fps);
    writer.Add(clip, nullptr, "builtin");
    writer.Finish();
  }
  LcmEndpoint lcm;
  std::vector<heft_lcm::vr_frame_t> frames;
  std::vector<std::chrono::steady_clock::time_point> arrivals;
  lcm.Subscribe<heft_lcm::vr_frame_t>(lcm_channels::kVrFrame, [&](const std::string&, const heft_lcm::vr_frame_t& f) {
    frames.push_back(f);
    arrivals.push_back(std::chrono::steady_clock::now());
  });
  auto replay = cluster::ChildProcess::Spawn(
      {cluster::ServiceBinary("heft"), "vr", "replay", dir.File("lib"), "--clip", clip.name}, dir.File("vr.log"));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (replay.running() && std::chrono::steady_clock::now() < deadline) lcm.HandleFor(0.005);
  ASSERT_TRUE(replay.Wait(10));
  EXPECT_EQ(replay.exit_code(), 0) << ReadAll(replay.log_path());
  lcm.HandleAvailable();

  ASSERT_EQ(static_cast<int>(frames.size()), clip.num_frames) << ReadAll(replay.log_path());
  const VrTrackerMap map = MakeVrTrackerMap(*robot, clip);
  for (int i = 0; i < clip.num_frames; ++i) {
    EXPECT_EQ(frames[i].seq, i);
    EXPECT_EQ(ValidateVrFrame(frames[i]), "");
    const heft_lcm::vr_frame_t expected = ClipVrFrame(clip, map, i, i, frames[i].timestamp_us);
    EXPECT_EQ(frames[i].names, expected.names);
    // The library stores float32 body poses: compare to float precision.
    for (int k = 0; k < expected.num_points; ++k) {
      for (int a = 0; a < 3; ++a) EXPECT_NEAR(frames[i].position[k][a], expected.position[k][a], 1e-5) << i;
    }
  }
  // 50 Hz by the sender's timestamps and by arrival.
  const double sent_hz = (clip.num_frames - 1) / ((frames.back().timestamp_us - frames.front().timestamp_us) * 1e-6);
  const double arrival_hz = (clip.num_frames - 1) / Seconds(arrivals.front(), arrivals.back());
  EXPECT_NEAR(sent_hz, 50.0, 5.0);
  EXPECT_NEAR(arrival_hz, 50.0, 10.0);
  auto summary = SummaryLine(replay.log_path(), "vr replay: ");
  EXPECT_EQ(summary["frames_sent"], std::to_string(clip.num_frames));
}

// The sim-to-sim path end to end: a raw VR-like walking stream (the VR
// artifact simulator's, of a procedural L7 walk) replays over LCM into
// teleop_gateway, which retargets it, runs the reference follower at
// 50 Hz through the safety layer and drives `heft robot sim` over LCM.
// The scripted follower has no balance (no trained L7 student exists
// here), so the simulated robot hangs on its gantry band the whole run:
// the test shows the interface, timing and tracking of the limbs, not
// walking balance. It reports the evaluation metrics (heft/eval) against
// the clean stream, and the root-relative keypoint error.
TEST_F(TeleopNetns, AVrWalkingStreamDrivesTheSimulatedRobotThroughTheGateway) {
  auto robot = RobotModel::Load(testing::RobotSpec("l7"));
  testing::TempDir dir;
  auto specs = SlowWalkSpecs(1, 3);
  specs[0].duration_s = 6.0;
  const Clip clean = GenerateMotion(*robot, specs[0]);
  config::VrArtifactConfig artifacts;
  artifacts.set_drift_xy_m_per_sqrt_s(0.02);
  artifacts.set_drift_bias_mps(0.0);
  const Clip raw = SimulateVrArtifacts(*robot, clean, artifacts, 5);
  {
    MotionLibraryWriter writer(dir.File("lib"), robot->name(), robot->joint_names(), robot->keypoint_names(),
                               clean.fps);
    writer.Add(clean, &raw, "procedural");
    writer.Finish();
  }
  LcmEndpoint lcm;
  std::vector<heft_lcm::sim_truth_t> truths;
  heft_lcm::gateway_status_t status{};
  status.mode = -1;
  status.reference_seq = -1;
  // (truth, the reference seq the gateway was at when it arrived)
  std::vector<int64_t> truth_seq;
  int64_t max_reference_seq = -1;
  std::map<int, int> modes;
  lcm.Subscribe<heft_lcm::gateway_status_t>(lcm_channels::kGatewayStatus,
                                            [&](const std::string&, const heft_lcm::gateway_status_t& s) {
                                              status = s;
                                              ++modes[s.mode];
                                              max_reference_seq = std::max(max_reference_seq, s.reference_seq);
                                            });
  lcm.Subscribe<heft_lcm::sim_truth_t>(lcm_channels::kSimTruth, [&](const std::string&, const heft_lcm::sim_truth_t& t) {
    if (status.mode == heft_lcm::gateway_status_t::POLICY && status.reference_seq >= 0) {
      truths.push_back(t);
      truth_seq.push_back(status.reference_seq);
    }
  });
  auto sim = cluster::ChildProcess::Spawn({cluster::ServiceBinary("heft"), "robot", "sim", "--robot", "l7",
                                           "--gantry-s", "60", "--duration", "25"},
                                          dir.File("sim.log"));
  auto gateway = cluster::ChildProcess::Spawn({cluster::ServiceBinary("teleop_gateway"), "--config",
                                               TolerantTeleopConfig(dir), "--auto-engage", "--duration", "22"},
                                              dir.File("gateway.log"));
  // Standby (2 s ramp) needs no VR; policy needs fresh frames: start the
  // stream once the gateway is in standby with its ramp done.
  ASSERT_TRUE(PumpUntil(lcm, [&] { return status.mode == heft_lcm::gateway_status_t::STANDBY; }, 15))
      << ReadAll(gateway.log_path());
  PumpUntil(lcm, [] { return false; }, 2.2);
  auto replay = cluster::ChildProcess::Spawn({cluster::ServiceBinary("heft"), "vr", "replay", dir.File("lib")},
                                             dir.File("vr.log"));
  ASSERT_TRUE(PumpUntil(lcm, [&] { return !replay.running(); }, 30)) << ReadAll(replay.log_path());
  // The last frames reach the reference's "now" 16 ticks (0.32 s) later.
  PumpUntil(lcm, [&] { return max_reference_seq >= clean.num_frames - 1; }, 3);
  ASSERT_TRUE(gateway.Wait(30));
  ASSERT_TRUE(sim.Wait(30));
  EXPECT_EQ(gateway.exit_code(), 0) << ReadAll(gateway.log_path());
  EXPECT_EQ(sim.exit_code(), 0) << ReadAll(sim.log_path());

  // The gateway engaged once and never left POLICY while the stream played
  // (the stream's end is a stale-VR fall back to standby, after it).
  const std::string gateway_log = ReadAll(gateway.log_path());
  EXPECT_NE(gateway_log.find("passive -> standby"), std::string::npos) << gateway_log;
  // The transitions the gateway printed at exit.
  std::vector<std::string> transitions;
  {
    std::istringstream lines(gateway_log);
    std::string line;
    while (std::getline(lines, line)) {
      if (line.rfind("transition ", 0) == 0) transitions.push_back(line.substr(line.find(' ', 11) + 1));
    }
  }
  ASSERT_GE(transitions.size(), 2u) << gateway_log;
  EXPECT_EQ(transitions[0], "passive -> standby: standby requested by auto-engage");
  EXPECT_EQ(transitions[1], "standby -> policy: policy requested by auto-engage");
  // After that only the stream's end (stale VR) and the exit's damping.
  for (size_t i = 2; i < transitions.size(); ++i) {
    const bool expected = transitions[i].rfind("policy -> standby: stale VR input", 0) == 0 ||
                          transitions[i].find("-> damping: the gateway is stopping") != std::string::npos;
    EXPECT_TRUE(expected) << transitions[i];
  }
  auto gw = SummaryLine(gateway.log_path(), "teleop_gateway: ");
  EXPECT_EQ(gw["vr_rejected"], "0");
  EXPECT_EQ(gw["state_rejected"], "0");
  EXPECT_EQ(gw["commands_refused"], "0");
  EXPECT_EQ(gw["guard_trips"], "0");
  EXPECT_EQ(max_reference_seq, clean.num_frames - 1) << "the reference reached the stream's last frame";
  auto rs = SummaryLine(sim.log_path(), "robot sim: ");
  EXPECT_EQ(rs["dropped_crc"], "0");
  EXPECT_EQ(rs["dropped_invalid"], "0");
  EXPECT_GE(std::stoll(rs["commands_applied"]), std::stoll(gw["commands_published"]) * 95 / 100);

  // Tracking, against the clean stream the raw one was made from.
  ASSERT_GT(truths.size(), 200u) << "sim truth while in POLICY";
  const int nk = robot->num_keypoints();
  double rel_mpjpe = 0;
  const EvalMetrics m = ScoreTruths(truths, truth_seq, clean, nk, &rel_mpjpe);
  std::printf("sim-to-sim tracking over %lld frames (robot on its gantry band): mpjpe_m=%.4f e_xy_m=%.3f "
              "root_lin_vel_error_mps=%.3f root_ang_vel_error_radps=%.3f root_relative_mpjpe_m=%.4f "
              "jitter_p99_us=%s compute_p99_us=%s\n",
              m.frames, m.mpjpe_m, m.final_xy_error_m, m.root_lin_vel_error_mps, m.root_ang_vel_error_radps, rel_mpjpe,
              gw["jitter_p99_us"].c_str(), gw["compute_p99_us"].c_str());
  // The limbs follow the reference (the root is held by the band).
  EXPECT_LT(rel_mpjpe, 0.08);
}

// The same path with the band released before the policy starts, on a
// standing stream the scripted follower can balance (squats and sways):
// the robot follows without falling. Then two safety cases over the real
// wire: every 25th command has its CRC corrupted after sealing (none may
// reach the robot), and an e-stop request must be answered by a damping
// command within one tick.
TEST_F(TeleopNetns, AStandingStreamIsFollowedWithoutFallingAndEStopDampsWithinATick) {
  auto robot = RobotModel::Load(testing::RobotSpec("l7"));
  testing::TempDir dir;
  const Clip clean = MakeSquatSwayClip(*robot, 8.0, 0.1);
  {
    MotionLibraryWriter writer(dir.File("lib"), robot->name(), robot->joint_names(), robot->keypoint_names(),
                               clean.fps);
    writer.Add(clean, nullptr, "builtin");
    writer.Finish();
  }
  LcmEndpoint lcm;
  heft_lcm::gateway_status_t status{};
  status.mode = -1;
  double min_height = 1e9;
  int policy_truths = 0;
  std::vector<std::pair<std::chrono::steady_clock::time_point, heft_lcm::robot_command_t>> commands;
  lcm.Subscribe<heft_lcm::gateway_status_t>(lcm_channels::kGatewayStatus,
                                            [&](const std::string&, const heft_lcm::gateway_status_t& s) { status = s; });
  lcm.Subscribe<heft_lcm::sim_truth_t>(lcm_channels::kSimTruth, [&](const std::string&, const heft_lcm::sim_truth_t& t) {
    if (status.mode != heft_lcm::gateway_status_t::POLICY) return;
    min_height = std::min(min_height, t.base_pos[2]);
    ++policy_truths;
  });
  lcm.Subscribe<heft_lcm::robot_command_t>(lcm_channels::kRobotCommand,
                                           [&](const std::string&, const heft_lcm::robot_command_t& c) {
                                             commands.emplace_back(std::chrono::steady_clock::now(), c);
                                           });
  // Commands are stamped as they are handled: pump in finer slices here.
  constexpr double kEStopSliceS = 0.002;
  // The band holds the robot through the 2 s standby ramp only.
  auto sim = cluster::ChildProcess::Spawn({cluster::ServiceBinary("heft"), "robot", "sim", "--robot", "l7",
                                           "--gantry-s", "2.5", "--duration", "20"},
                                          dir.File("sim.log"));
  auto gateway = cluster::ChildProcess::Spawn(
      {cluster::ServiceBinary("teleop_gateway"), "--config", TolerantTeleopConfig(dir), "--auto-engage",
       "--duration", "18", "--fault-corrupt-crc-every", "25"},
      dir.File("gateway.log"));
  ASSERT_TRUE(PumpUntil(lcm, [&] { return status.mode == heft_lcm::gateway_status_t::STANDBY; }, 15, kEStopSliceS))
      << ReadAll(gateway.log_path());
  auto replay = cluster::ChildProcess::Spawn(
      {cluster::ServiceBinary("heft"), "vr", "replay", dir.File("lib"), "--clean"}, dir.File("vr.log"));
  ASSERT_TRUE(PumpUntil(lcm, [&] { return status.mode == heft_lcm::gateway_status_t::POLICY; }, 15, kEStopSliceS))
      << ReadAll(gateway.log_path());
  // Six seconds of policy with the band gone.
  PumpUntil(lcm, [] { return false; }, 6.0, kEStopSliceS);
  ASSERT_EQ(status.mode, heft_lcm::gateway_status_t::POLICY) << ReadAll(gateway.log_path());
  EXPECT_GT(policy_truths, 250);
  EXPECT_GT(min_height, 0.8) << "the robot fell while following";
  // E-stop from here: the first damping command must follow within a tick.
  heft_lcm::mode_request_t estop{};
  estop.timestamp_us = RealtimeNowUs();
  estop.seq = 1;
  estop.estop = true;
  estop.mode = heft_lcm::mode_request_t::DAMPING;
  estop.source = "test";
  const size_t before = commands.size();
  const auto sent = std::chrono::steady_clock::now();
  ASSERT_TRUE(lcm.Publish(lcm_channels::kModeRequest, estop));
  auto damping_seen = [&] {
    for (size_t i = before; i < commands.size(); ++i) {
      const auto& c = commands[i].second;
      bool damping = c.num_joints > 0;
      for (int j = 0; j < c.num_joints; ++j) damping &= c.kp[j] == 0.0f && c.kd[j] > 0.0f;
      if (damping) return true;
    }
    return false;
  };
  ASSERT_TRUE(PumpUntil(lcm, damping_seen, 1.0, kEStopSliceS)) << ReadAll(gateway.log_path());
  double first_damping_ms = -1;
  for (size_t i = before; i < commands.size() && first_damping_ms < 0; ++i) {
    const auto& c = commands[i].second;
    bool damping = true;
    for (int j = 0; j < c.num_joints; ++j) damping &= c.kp[j] == 0.0f && c.kd[j] > 0.0f;
    if (damping) first_damping_ms = std::chrono::duration<double, std::milli>(commands[i].first - sent).count();
  }
  std::printf("e-stop -> first damping command on the wire: %.2f ms\n", first_damping_ms);
  // The gateway answers an e-stop at once, not at its next tick: that is
  // tested to the tick on a synthetic clock (gateway_test.cc). Across three
  // processes on a loaded 2-core machine a process can stall for a few
  // hundred ms (265 ms seen in CI), so here the bound is a margin.
  EXPECT_LT(first_damping_ms, 500.0) << "an e-stop was answered late";
  ASSERT_TRUE(gateway.Wait(30));
  ASSERT_TRUE(sim.Wait(30));
  replay.Stop(5);
  const std::string gateway_log = ReadAll(gateway.log_path());
  EXPECT_NE(gateway_log.find("-> damping: e-stop from test"), std::string::npos) << gateway_log;
  auto gw = SummaryLine(gateway.log_path(), "teleop_gateway: ");
  auto rs = SummaryLine(sim.log_path(), "robot sim: ");
  EXPECT_GE(std::stoll(gw["emergency_commands"]), 1);
  // Every 25th command was corrupted after sealing: refused, never sent.
  EXPECT_GT(std::stoll(gw["commands_refused_at_send"]), 20) << gateway_log;
  EXPECT_EQ(rs["dropped_crc"], "0") << "a corrupted command reached the robot";
  EXPECT_EQ(gw["guard_trips"], "0");
  // Every command that went out was applied (the last exit damping may race the sim's end).
  EXPECT_GE(std::stoll(rs["commands_applied"]) + 2,
            std::stoll(gw["commands_published"]) + std::stoll(gw["emergency_commands"]));
}

// The shipped G1 student on the gateway with no gantry band from the
// moment the policy engages: a raw VR-like walk (the artifact simulator's,
// at its default strength, of a slow walk made with a seed no training set
// uses) replays over LCM into teleop_gateway running
// configs/teleop/g1.textproto as shipped (models/g1/policies/student.policy),
// which drives `heft robot sim --robot g1`. The band holds the robot only
// until the standby ramp has it standing; the replay starts after the band
// is gone. The robot must not fall, through the stream and while the
// gateway holds its last frame after it; e_XY and root-relative MPJPE are
// bounded against the clean stream the raw one was made from (and
// reported against the offline reconstruction of the raw stream, the only
// reference a real VR session would have).
TEST_F(TeleopNetns, TheShippedG1StudentStaysUpOnARawVrWalkWithNoGantry) {
  auto robot = RobotModel::Load(testing::RobotSpec("g1"));
  testing::TempDir dir;
  config::TeleopConfig teleop = LoadTeleopConfig(SourcePath("configs/teleop/g1.textproto"));
  if (teleop.policy() == "builtin:reference") {
    GTEST_SKIP() << "configs/teleop/g1.textproto runs builtin:reference: this test runs once scripts/reference-run "
                    "has shipped models/g1/policies/student.policy and the config names it";
  }
  ASSERT_TRUE(fs::exists(teleop.policy())) << teleop.policy();
  // Stale-input limits widened as in TolerantTeleopConfig (a loaded 2-core
  // machine stalls a process for a quarter of a second).
  teleop.set_stale_state_ms(1000);
  teleop.set_stale_vr_ms(1000);
  teleop.set_max_vr_frame_age_ms(2000);
  const std::string teleop_path = dir.File("g1_teleop.textproto");
  std::ofstream(teleop_path) << TextProtoString(teleop);

  auto specs = SlowWalkSpecs(1, 2027);
  specs[0].duration_s = 8.0;
  const Clip clean = GenerateMotion(*robot, specs[0]);
  const Clip raw = SimulateVrArtifacts(*robot, clean, config::VrArtifactConfig(), 5);
  const Clip reconstructed = ReconstructClip(*robot, raw, config::ReconstructionConfig());
  {
    MotionLibraryWriter writer(dir.File("lib"), robot->name(), robot->joint_names(), robot->keypoint_names(),
                               clean.fps);
    writer.Add(clean, &raw, "procedural");
    writer.Finish();
  }
  // 500 Hz physics: the band lets go at tick 1,500 (3 s of sim time).
  constexpr double kGantryS = 3.0;
  constexpr int64_t kGantryTicks = 1500;
  LcmEndpoint lcm;
  heft_lcm::gateway_status_t status{};
  status.mode = -1;
  status.reference_seq = -1;
  std::vector<heft_lcm::sim_truth_t> truths;
  std::vector<int64_t> truth_seq;
  int64_t max_reference_seq = -1, latest_tick = -1;
  double min_height = 1e9;
  lcm.Subscribe<heft_lcm::gateway_status_t>(lcm_channels::kGatewayStatus,
                                            [&](const std::string&, const heft_lcm::gateway_status_t& s) {
                                              status = s;
                                              max_reference_seq = std::max(max_reference_seq, s.reference_seq);
                                            });
  lcm.Subscribe<heft_lcm::sim_truth_t>(lcm_channels::kSimTruth, [&](const std::string&, const heft_lcm::sim_truth_t& t) {
    latest_tick = t.tick;
    min_height = std::min(min_height, latest_tick >= kGantryTicks ? t.base_pos[2] : 1e9);
    // The policy's samples while the stream plays (not the hold at its last
    // frame after it ends).
    if (status.mode == heft_lcm::gateway_status_t::POLICY && status.reference_seq >= 0 &&
        (truth_seq.empty() || truth_seq.back() < clean.num_frames - 1)) {
      truths.push_back(t);
      truth_seq.push_back(status.reference_seq);
    }
  });
  auto sim = cluster::ChildProcess::Spawn({cluster::ServiceBinary("heft"), "robot", "sim", "--robot", "g1",
                                           "--gantry-s", "3", "--duration", "30"},
                                          dir.File("sim.log"));
  auto gateway = cluster::ChildProcess::Spawn({cluster::ServiceBinary("teleop_gateway"), "--config", teleop_path,
                                               "--auto-engage", "--duration", "27"},
                                              dir.File("gateway.log"));
  ASSERT_TRUE(PumpUntil(lcm, [&] { return status.mode == heft_lcm::gateway_status_t::STANDBY; }, 15))
      << ReadAll(gateway.log_path());
  // The robot stands in standby on its own before the stream starts.
  ASSERT_TRUE(PumpUntil(lcm, [&] { return latest_tick >= kGantryTicks + 250; }, 15)) << ReadAll(sim.log_path());
  ASSERT_EQ(status.mode, heft_lcm::gateway_status_t::STANDBY) << ReadAll(gateway.log_path());
  auto replay = cluster::ChildProcess::Spawn({cluster::ServiceBinary("heft"), "vr", "replay", dir.File("lib")},
                                             dir.File("vr.log"));
  ASSERT_TRUE(PumpUntil(lcm, [&] { return !replay.running(); }, 30)) << ReadAll(replay.log_path());
  // Until a truth at the stream's last frame is in (the status that says
  // so can be handled before it).
  PumpUntil(lcm, [&] { return !truth_seq.empty() && truth_seq.back() >= clean.num_frames - 1; }, 5);
  // The robot must stay up while the gateway holds the last reference too.
  PumpUntil(lcm, [&] { return !gateway.running(); }, 40);
  ASSERT_TRUE(gateway.Wait(40));
  ASSERT_TRUE(sim.Wait(40));
  EXPECT_EQ(gateway.exit_code(), 0) << ReadAll(gateway.log_path());
  EXPECT_EQ(sim.exit_code(), 0) << ReadAll(sim.log_path());
  const std::string gateway_log = ReadAll(gateway.log_path());
  EXPECT_NE(gateway_log.find(teleop.policy()), std::string::npos) << "the gateway runs the shipped student\n"
                                                                   << gateway_log;
  EXPECT_NE(ReadAll(sim.log_path()).find(fmt::format("gantry released at {:.2f} s", kGantryS)), std::string::npos);
  auto gw = SummaryLine(gateway.log_path(), "teleop_gateway: ");
  EXPECT_EQ(gw["vr_rejected"], "0");
  EXPECT_EQ(gw["state_rejected"], "0");
  EXPECT_EQ(gw["commands_refused"], "0");
  EXPECT_EQ(gw["guard_trips"], "0") << gateway_log;
  EXPECT_EQ(max_reference_seq, clean.num_frames - 1) << "the reference reached the stream's last frame";

  ASSERT_GT(truths.size(), 300u) << "sim truth while in POLICY\n" << gateway_log;
  for (const auto& t : truths) ASSERT_GE(t.tick, kGantryTicks) << "the band was on while the policy ran";
  // One engagement that follows the stream from its start to its end.
  // Auto-engage asks every 25 ticks, and the window needs 23 fresh frames,
  // so it engages by the stream's 48th frame, with "now" 6 frames (the
  // future steps) behind: frame 42, plus 18 frames (360 ms) for a stalled
  // process on a loaded machine.
  EXPECT_LE(truth_seq.front(), 60) << "engaged late";
  EXPECT_EQ(truth_seq.back(), clean.num_frames - 1);
  for (size_t i = 1; i < truth_seq.size(); ++i) ASSERT_GE(truth_seq[i], truth_seq[i - 1]) << "at sample " << i;
  EXPECT_GT(min_height, 0.5) << "the robot fell (after the band let go, in any mode)";
  const int nk = robot->num_keypoints();
  double rel_clean = 0, rel_recon = 0;
  const EvalMetrics m = ScoreTruths(truths, truth_seq, clean, nk, &rel_clean);
  const EvalMetrics mr = ScoreTruths(truths, truth_seq, reconstructed, nk, &rel_recon);
  // The control: a robot that stood still in the pose it engaged in.
  double rel_still = 0;
  ScoreTruths(std::vector<heft_lcm::sim_truth_t>(truths.size(), truths.front()), truth_seq, clean, nk, &rel_still);
  // The walk the policy followed: from the first sample's reference frame to the last's.
  const size_t first = 3 * static_cast<size_t>(truth_seq.front()), last = 3 * static_cast<size_t>(truth_seq.back());
  const double walked = std::hypot(clean.root_pos[last] - clean.root_pos[first],
                                   clean.root_pos[last + 1] - clean.root_pos[first + 1]);
  std::printf("shipped G1 student, no gantry, raw VR walk of %.2f m over %lld frames: against clean e_xy_m=%.3f "
              "root_relative_mpjpe_m=%.4f mpjpe_m=%.4f; against the reconstruction e_xy_m=%.3f "
              "root_relative_mpjpe_m=%.4f; standing still root_relative_mpjpe_m=%.4f; min_base_height_m=%.3f policy_ticks=%s reach_limited_ticks=%s "
              "step_limited_ticks=%s jitter_p99_us=%s compute_p99_us=%s\n",
              walked, m.frames, m.final_xy_error_m, rel_clean, m.mpjpe_m, mr.final_xy_error_m, rel_recon, rel_still,
              min_height,
              gw["policy_ticks"].c_str(), gw["reach_limited_ticks"].c_str(), gw["step_limited_ticks"].c_str(),
              gw["jitter_p99_us"].c_str(), gw["compute_p99_us"].c_str());
  // Bounds at what the shipped student does (docs/results.md): it stays up,
  // but it does not yet walk with its reference (e_XY about the distance
  // walked, 1.3 m), and its root-relative error (0.093-0.107 m) is about 4x
  // that of standing still in the engage pose (0.023 m: this slow walk
  // barely moves the limbs relative to the root, and standing keeps the
  // engage heading). They catch a student that wanders off or flails more;
  // tighten them with the next student that walks (the paper's G1: e_XY
  // 0.544 m on ~3 m VR walks).
  EXPECT_LT(m.final_xy_error_m, walked + 0.5) << "the robot wandered off its reference";
  EXPECT_LT(rel_clean, 0.13);
}

// The gateway's fault soak (heft bench teleop --soak-minutes): 45 s of
// seeded VR and state dropouts, NaN frames, forged commands at
// the robot, e-stops and out-of-order requests, each answered as
// documented, and no command out of its limits.
TEST_F(TeleopNetns, FortyFiveSecondsOfSeededFaultsGetTheDocumentedResponses) {
  testing::TempDir dir;
  auto soak = cluster::ChildProcess::Spawn(
      {cluster::ServiceBinary("heft"), "bench", "teleop", "--soak-minutes", "0.75", "--seed", "5"},
      dir.File("soak.log"));
  ASSERT_TRUE(soak.Wait(120)) << ReadAll(soak.log_path());
  const std::string log = ReadAll(soak.log_path());
  std::printf("%s", log.substr(log.find("fault ")).c_str());
  // The keys, not the exit code: the exit code also fails on a response
  // past its budget plus 250 ms, which a loaded CI machine can cause; a
  // wrong response or a bad command cannot come from load.
  auto kv = SummaryLine(soak.log_path(), "soak_minutes=");
  ASSERT_FALSE(kv["faults"].empty()) << log;
  EXPECT_EQ(kv["wrong"], "0") << log;
  EXPECT_EQ(kv["command_violations"], "0") << log;
  EXPECT_EQ(kv["engage_failures"], "0") << log;
  for (const char* kind : {"vr_dropout", "state_dropout", "nan_frame", "bad_crc_at_robot", "estop",
                           "mode_out_of_order", "damping_latch"}) {
    EXPECT_GE(std::stoi(kv[kind].empty() ? "0" : kv[kind]), 1) << kind << " never ran\n" << log;
  }
  EXPECT_GT(std::stoi(kv["commands_checked"]), 500) << log;
}

}  // namespace
}  // namespace heft

// Re-executes this binary inside a fresh network namespace (as root), or
// runs every test as skipped with the reason when that is not possible.
int main(int argc, char** argv) {
  heft::ReexecInOwnNetworkNamespace(heft::kInsideEnv, argc, argv, &heft::g_skip_reason);
  if (!heft::g_skip_reason.empty()) heft::g_skip_reason += ": LCM multicast tests skipped";
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

// The teleop gateway's modes and safety layer, driven with synthetic
// messages on a synthetic clock (no I/O): each case checks the mode it
// leads to and when, to the tick.
#include "heft/teleop/gateway.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "heft/common/math.h"
#include "heft/common/paths.h"
#include "heft/motion/procedural.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/onnx_policy.h"
#include "heft/sim/action_map.h"
#include "heft/sim/env_config.h"
#include "heft/teleop/vr_stream.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

constexpr int64_t kTickUs = 20000;
constexpr int64_t kStart = 1'700'000'000'000'000;  // a realistic CLOCK_REALTIME

class Gateway : public ::testing::Test {
 protected:
  void SetUp() override {
    robot_ = RobotModel::Load(testing::RobotSpec("l7"));
    env_ = LoadEnvConfig(SourcePath("configs/env/l7_tracking.textproto"));
    config_.set_robot("l7");
    config_.set_policy("builtin:reference");
    auto specs = SlowWalkSpecs(1, 3);
    specs[0].duration_s = 8.0;
    clip_ = GenerateMotion(*robot_, specs[0]);
    trackers_ = MakeVrTrackerMap(*robot_, clip_);
    Make();
  }
  void Make(std::unique_ptr<TeleopPolicy> policy = nullptr) {
    const auto layouts = BuildObsLayouts(env_, robot_->num_joints(), robot_->num_keypoints());
    if (!policy) policy = LoadTeleopPolicy(config_.policy(), *robot_, layouts.student);
    gw_ = std::make_unique<TeleopGateway>(config_, robot_, env_, std::move(policy));
  }
  heft_lcm::robot_state_t State() {
    heft_lcm::robot_state_t s{};
    s.tick = ++state_tick_;
    s.timestamp_us = now_;
    s.num_joints = robot_->num_joints();
    s.q.assign(robot_->init_pos().begin(), robot_->init_pos().end());
    s.dq.assign(s.num_joints, 0.0f);
    s.tau_est.assign(s.num_joints, 0.0f);
    s.imu_quat[0] = 1;
    s.imu_acc[2] = 9.81f;
    return s;
  }
  heft_lcm::vr_frame_t Vr() {
    return ClipVrFrame(clip_, trackers_, static_cast<int>(vr_seq_), vr_seq_, now_);
  }
  heft_lcm::mode_request_t Request(int8_t mode, bool estop = false) {
    heft_lcm::mode_request_t r{};
    r.timestamp_us = now_;
    r.seq = ++request_seq_;
    r.mode = mode;
    r.estop = estop;
    r.source = "test";
    return r;
  }
  // Advances one tick: state (unless stopped), VR (unless stopped), Tick.
  bool Step(heft_lcm::robot_command_t* cmd = nullptr) {
    now_ += kTickUs;
    if (feed_state_) gw_->OnRobotState(tilted_ ? Tilted() : State(), now_ - 1000);
    if (feed_vr_) {
      gw_->OnVrFrame(Vr(), now_ - 2000);
      ++vr_seq_;
    }
    heft_lcm::robot_command_t local;
    return gw_->Tick(now_, cmd ? cmd : &local);
  }
  heft_lcm::robot_state_t Tilted() {
    auto s = State();
    const Quat q(Eigen::AngleAxisd(tilt_rad_, Vec3::UnitX()));
    s.imu_quat[0] = static_cast<float>(q.w());
    s.imu_quat[1] = static_cast<float>(q.x());
    s.imu_quat[2] = static_cast<float>(q.y());
    s.imu_quat[3] = static_cast<float>(q.z());
    return s;
  }
  void StepFor(double seconds) {
    const int n = static_cast<int>(std::lround(seconds * 1e6 / kTickUs));
    for (int i = 0; i < n; ++i) Step();
  }
  // PASSIVE -> STANDBY -> (ramp) -> POLICY.
  void Engage() {
    Step();
    gw_->OnModeRequest(Request(heft_lcm::mode_request_t::STANDBY), now_);
    ASSERT_EQ(gw_->mode(), TeleopMode::kStandby);
    StepFor(config_.standby_ramp_s() + 0.04);
    gw_->OnModeRequest(Request(heft_lcm::mode_request_t::POLICY), now_);
    ASSERT_EQ(gw_->mode(), TeleopMode::kPolicy) << gw_->counters().last_rejection;
  }
  const TeleopTransition& Last() const { return gw_->transitions().back(); }

  std::shared_ptr<const RobotModel> robot_;
  config::EnvConfig env_;
  config::TeleopConfig config_;
  Clip clip_;
  VrTrackerMap trackers_;
  std::unique_ptr<TeleopGateway> gw_;
  int64_t now_ = kStart, state_tick_ = 0, vr_seq_ = 0, request_seq_ = 0;
  bool feed_state_ = true, feed_vr_ = true, tilted_ = false;
  double tilt_rad_ = 0;
};

TEST_F(Gateway, StartsPassiveThenStandbyRampsToTheInitPoseThenPolicyTracks) {
  heft_lcm::robot_command_t cmd;
  EXPECT_FALSE(gw_->Tick(now_, &cmd)) << "no robot state: nothing to send";
  ASSERT_TRUE(Step(&cmd));
  EXPECT_EQ(gw_->mode(), TeleopMode::kPassive);
  for (int j = 0; j < cmd.num_joints; ++j) {
    EXPECT_EQ(cmd.kp[j], 0.0f);
    EXPECT_EQ(cmd.kd[j], 0.0f);
  }
  EXPECT_TRUE(CommandSendable(cmd, robot_->num_joints(), nullptr));
  // Policy straight from passive is refused.
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::POLICY), now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kPassive);
  EXPECT_EQ(gw_->counters().mode_requests_rejected, 1);
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::STANDBY), now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kStandby);
  ASSERT_TRUE(Step(&cmd));
  const auto& spec = robot_->spec();
  EXPECT_NEAR(cmd.kp[0], robot_->kp()[0] * spec.standby_kp_scale(), 1e-3);
  // Policy before the ramp is done is refused; after it, accepted.
  StepFor(1.0);
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::POLICY), now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kStandby);
  EXPECT_NE(gw_->counters().last_rejection.find("ramp has not finished"), std::string::npos);
  StepFor(1.1);
  ASSERT_TRUE(Step(&cmd));
  for (int j = 0; j < cmd.num_joints; ++j) EXPECT_NEAR(cmd.q_des[j], robot_->init_pos()[j], 1e-4);
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::POLICY), now_);
  ASSERT_EQ(gw_->mode(), TeleopMode::kPolicy) << gw_->counters().last_rejection;
  StepFor(1.0);
  ASSERT_TRUE(Step(&cmd));
  EXPECT_EQ(gw_->mode(), TeleopMode::kPolicy);
  // The scripted follower runs on the standby gains (a student on the policy gains).
  EXPECT_NEAR(cmd.kp[0], robot_->kp()[0] * spec.standby_kp_scale(), 1e-3);
  EXPECT_EQ(gw_->counters().policy_ticks, 51);  // 50 ticks, then one more
  // The reference lags the newest VR frame by the future steps (16 ticks).
  const auto status = gw_->Status(now_);
  EXPECT_EQ(gw_->reference_delay_ticks(), 16);
  EXPECT_FLOAT_EQ(status.reference_latency_ms, 320.0f);
  EXPECT_EQ(status.reference_seq, vr_seq_ - 1 - 16);
  EXPECT_EQ(status.mode, heft_lcm::gateway_status_t::POLICY);
  // Every transition was logged with its cause.
  ASSERT_EQ(gw_->transitions().size(), 2u);
  EXPECT_EQ(gw_->transitions()[0].cause, "standby requested by test");
  EXPECT_EQ(gw_->transitions()[1].cause, "policy requested by test");
}

// A policy that always outputs one action vector.
class FixedActionPolicy final : public TeleopPolicy {
 public:
  FixedActionPolicy(int dim, std::vector<float> action) : dim_(dim), action_(std::move(action)) {}
  int observation_dim() const override { return dim_; }
  void Act(const float*, float* action) override { std::copy(action_.begin(), action_.end(), action); }
  std::string Describe() const override { return "fixed action"; }
  bool uses_standby_gains() const override { return true; }

 private:
  int dim_;
  std::vector<float> action_;
};

// action.offset RAW_REFERENCE in deployment, as in training: a zero action
// targets the raw reference's current joints, which is what the scripted
// follower targets under DEFAULT_POSE, so the two command the same q_des
// tick for tick; the reference follower itself outputs zero there.
TEST_F(Gateway, ResidualActionsTargetTheRawReferenceAsTheFollowerDoes) {
  std::vector<heft_lcm::robot_command_t> follower;
  for (int pass = 0; pass < 3; ++pass) {
    now_ = kStart, state_tick_ = 0, vr_seq_ = 0, request_seq_ = 0;
    env_ = LoadEnvConfig(SourcePath("configs/env/l7_tracking.textproto"));
    if (pass > 0) env_.mutable_action()->set_offset(config::ActionConfig::RAW_REFERENCE);
    const int dim = BuildObsLayouts(env_, robot_->num_joints(), robot_->num_keypoints()).student.dim();
    if (pass == 1) {
      Make(std::make_unique<FixedActionPolicy>(dim, std::vector<float>(robot_->num_joints(), 0.0f)));
    } else {
      Make();  // builtin:reference
    }
    Engage();
    for (int t = 0; t < 100; ++t) {
      heft_lcm::robot_command_t cmd;
      ASSERT_TRUE(Step(&cmd));
      ASSERT_EQ(gw_->mode(), TeleopMode::kPolicy);
      if (pass == 0) {
        follower.push_back(cmd);
        continue;
      }
      for (int j = 0; j < cmd.num_joints; ++j) {
        EXPECT_NEAR(cmd.q_des[j], follower[t].q_des[j], 1e-5) << "pass " << pass << " tick " << t << " joint " << j;
      }
    }
  }
}

TEST_F(Gateway, StaleVrHoldsTheLastReferenceThenRampsToStandby) {
  Engage();
  StepFor(1.0);
  const int64_t stopped = now_;  // the last frame arrived 2 ms before this tick
  feed_vr_ = false;
  const int64_t held_seq = gw_->Status(now_).reference_seq;
  // Fresh for 100 ms, then held for 0.5 s: still POLICY at +0.58 s.
  StepFor(0.58);
  EXPECT_EQ(gw_->mode(), TeleopMode::kPolicy);
  EXPECT_EQ(gw_->counters().stale_vr_events, 1);
  EXPECT_GT(gw_->counters().held_reference_ticks, 20);
  // The held reference plays out the buffered future, then stays at the newest frame.
  EXPECT_EQ(gw_->Status(now_).reference_seq, held_seq + 16);
  StepFor(0.1);
  ASSERT_EQ(gw_->mode(), TeleopMode::kStandby);
  const double after_s = (Last().time_us - stopped) / 1e6;
  // Stale after > 100 ms (first tick at +0.12 s), standby after the 0.5 s hold: within one tick of +0.62 s.
  EXPECT_GE(after_s, 0.62 - 1e-9);
  EXPECT_LE(after_s, 0.62 + 0.02 + 1e-9);
  EXPECT_NE(Last().cause.find("stale VR input"), std::string::npos) << Last().cause;
  // VR back: policy again on request.
  feed_vr_ = true;
  StepFor(config_.standby_ramp_s() + 0.04);
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::POLICY), now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kPolicy) << gw_->counters().last_rejection;
}

TEST_F(Gateway, StaleRobotStateDampsWithinOneTickOfTheLimit) {
  Engage();
  StepFor(0.5);
  const int64_t last_state = now_ - 1000;
  feed_state_ = false;
  heft_lcm::robot_command_t cmd;
  for (int i = 0; i < 5 && gw_->mode() == TeleopMode::kPolicy; ++i) Step(&cmd);
  ASSERT_EQ(gw_->mode(), TeleopMode::kDamping);
  const double ms = (Last().time_us - last_state) / 1000.0;
  EXPECT_GT(ms, 50.0);
  EXPECT_LE(ms, 50.0 + 20.0);
  EXPECT_NE(Last().cause.find("stale robot state"), std::string::npos) << Last().cause;
  // The very command of that tick is damping: no stiffness, damping gains.
  for (int j = 0; j < cmd.num_joints; ++j) {
    EXPECT_EQ(cmd.kp[j], 0.0f);
    EXPECT_NEAR(cmd.kd[j], robot_->kd()[j], 1e-4);
  }
  EXPECT_EQ(gw_->counters().stale_state_events, 1);
  // State back: still latched in damping until an operator goes passive.
  feed_state_ = true;
  StepFor(0.2);
  EXPECT_EQ(gw_->mode(), TeleopMode::kDamping);
}

TEST_F(Gateway, EStopDampsAtOnceAndStaysLatchedUntilPassive) {
  Engage();
  StepFor(0.3);
  EXPECT_TRUE(gw_->OnModeRequest(Request(heft_lcm::mode_request_t::POLICY, /*estop=*/true), now_));
  EXPECT_EQ(gw_->mode(), TeleopMode::kDamping);
  EXPECT_EQ(Last().time_us, now_);
  heft_lcm::robot_command_t cmd;
  ASSERT_TRUE(gw_->EmergencyCommand(now_, &cmd));
  for (int j = 0; j < cmd.num_joints; ++j) EXPECT_EQ(cmd.kp[j], 0.0f);
  EXPECT_TRUE(CommandSendable(cmd, robot_->num_joints(), nullptr));
  ASSERT_TRUE(Step(&cmd));
  for (int j = 0; j < cmd.num_joints; ++j) EXPECT_EQ(cmd.kp[j], 0.0f);
  // Standby or policy requests are refused while latched.
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::STANDBY), now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kDamping);
  EXPECT_NE(gw_->counters().last_rejection.find("latched"), std::string::npos);
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::PASSIVE), now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kPassive);
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::STANDBY), now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kStandby);
}

TEST_F(Gateway, BadVrFramesAreRejectedCountedAndChangeNothing) {
  Engage();
  StepFor(0.2);
  const int64_t frames = gw_->counters().vr_frames;
  auto expect_rejected = [&](heft_lcm::vr_frame_t f, const std::string& text) {
    const int64_t before = gw_->counters().vr_rejected;
    gw_->OnVrFrame(f, now_);
    EXPECT_EQ(gw_->counters().vr_rejected, before + 1) << text;
    EXPECT_NE(gw_->counters().last_rejection.find(text), std::string::npos) << gw_->counters().last_rejection;
    EXPECT_EQ(gw_->mode(), TeleopMode::kPolicy);
  };
  auto f = Vr();
  f.position[1][2] = std::numeric_limits<double>::quiet_NaN();
  expect_rejected(f, "position[1][2] ('left_hand')");
  f = Vr();
  f.orientation[3][0] = std::numeric_limits<double>::infinity();
  expect_rejected(f, "orientation[3]");
  f = Vr();
  f.position[0][0] = 1e4;
  expect_rejected(f, "position[0][0]");
  // From the future (200 ms ahead; tolerance 50 ms).
  f = Vr();
  f.seq = vr_seq_ + 100;
  f.timestamp_us = now_ + 200000;
  expect_rejected(f, "in the future");
  // Backwards in time, and a repeated seq.
  f = Vr();
  f.seq = vr_seq_ + 101;
  f.timestamp_us = now_ - 100000;  // older than the last accepted frame
  expect_rejected(f, "goes backwards");
  f = Vr();
  f.seq = vr_seq_ - 1;
  f.timestamp_us = now_ + 1000;
  expect_rejected(f, "goes backwards");
  // A frame without the hands.
  f = Vr();
  f.seq = vr_seq_ + 102;
  f.timestamp_us = now_ + 1000;
  f.names[1] = "elbow";
  expect_rejected(f, "needs trackers head, left_hand and right_hand");
  EXPECT_EQ(gw_->counters().vr_frames, frames);
  // Good frames keep flowing and the policy keeps running.
  StepFor(0.5);
  EXPECT_EQ(gw_->mode(), TeleopMode::kPolicy);
  EXPECT_GT(gw_->counters().vr_frames, frames);
}

TEST_F(Gateway, BadRobotStatesAndModeRequestsAreRejectedAndCounted) {
  Engage();
  auto s = State();
  s.q[3] = std::numeric_limits<float>::quiet_NaN();
  gw_->OnRobotState(s, now_);
  EXPECT_EQ(gw_->counters().state_rejected, 1);
  EXPECT_NE(gw_->counters().last_rejection.find("q[3]"), std::string::npos) << gw_->counters().last_rejection;
  s = State();
  s.tick = 1;  // repeats an old tick
  gw_->OnRobotState(s, now_);
  EXPECT_EQ(gw_->counters().state_rejected, 2);
  s = State();
  s.num_joints = 12;
  gw_->OnRobotState(s, now_);
  EXPECT_EQ(gw_->counters().state_rejected, 3);
  // Replayed and stale mode requests.
  auto r = Request(heft_lcm::mode_request_t::PASSIVE);
  r.seq = 1;
  gw_->OnModeRequest(r, now_);
  EXPECT_NE(gw_->counters().last_rejection.find("replayed or reordered"), std::string::npos);
  r = Request(heft_lcm::mode_request_t::PASSIVE);
  r.timestamp_us = now_ - 5'000'000;
  gw_->OnModeRequest(r, now_);
  EXPECT_NE(gw_->counters().last_rejection.find("from now"), std::string::npos);
  r = Request(9);
  gw_->OnModeRequest(r, now_);
  EXPECT_NE(gw_->counters().last_rejection.find("mode 9"), std::string::npos);
  EXPECT_EQ(gw_->mode(), TeleopMode::kPolicy);
  EXPECT_EQ(gw_->counters().mode_requests_rejected, 3);
}

TEST_F(Gateway, GuardsOnTiltJointVelocityAndGyroDamp) {
  Engage();
  StepFor(0.2);
  tilted_ = true;
  tilt_rad_ = 70.0 * M_PI / 180.0;
  Step();
  ASSERT_EQ(gw_->mode(), TeleopMode::kDamping);
  EXPECT_NE(Last().cause.find("base tilt 70.0 deg > 60 deg"), std::string::npos) << Last().cause;
  EXPECT_EQ(gw_->counters().guard_trips, 1);

  auto restart = [&] {
    tilted_ = false;
    gw_->OnModeRequest(Request(heft_lcm::mode_request_t::PASSIVE), now_);
    Engage();
  };
  restart();
  feed_state_ = false;
  auto s = State();
  s.dq[5] = 40.0f;
  gw_->OnRobotState(s, now_);
  heft_lcm::robot_command_t cmd;
  gw_->Tick(now_ + 100, &cmd);
  ASSERT_EQ(gw_->mode(), TeleopMode::kDamping);
  EXPECT_NE(Last().cause.find("velocity 40.00 rad/s"), std::string::npos) << Last().cause;
  feed_state_ = true;
  restart();
  feed_state_ = false;
  s = State();
  s.imu_gyro[1] = 15.0f;
  gw_->OnRobotState(s, now_);
  gw_->Tick(now_ + 100, &cmd);
  ASSERT_EQ(gw_->mode(), TeleopMode::kDamping);
  EXPECT_NE(Last().cause.find("gyro[1] 15.00"), std::string::npos) << Last().cause;
}

// A policy that slams every joint from one end of the action range to the
// other each tick, far outside the joint limits.
class BangBangPolicy final : public TeleopPolicy {
 public:
  BangBangPolicy(int dim, int nq) : dim_(dim), nq_(nq) {}
  int observation_dim() const override { return dim_; }
  void Act(const float*, float* action) override {
    sign_ = -sign_;
    for (int j = 0; j < nq_; ++j) action[j] = 10.0f * sign_ * (j % 2 ? 1.0f : -1.0f);
  }
  std::string Describe() const override { return "bang-bang (test)"; }

 private:
  int dim_, nq_;
  float sign_ = 1;
};

TEST_F(Gateway, CommandsStayInsideJointTorqueAndRateLimits) {
  const auto layouts = BuildObsLayouts(env_, robot_->num_joints(), robot_->num_keypoints());
  Make(std::make_unique<BangBangPolicy>(layouts.student.dim(), robot_->num_joints()));
  Engage();
  heft_lcm::robot_command_t prev, cmd;
  // The last standby command is the first "previous": the switch to policy is checked too.
  ASSERT_TRUE(Step(&prev));
  const double margin = config_.joint_limit_margin_rad();
  int range_bound = 0, step_bound = 0;
  for (int i = 0; i < 100; ++i) {
    // The measured joints wander too.
    ASSERT_TRUE(Step(&cmd));
    for (int j = 0; j < cmd.num_joints; ++j) {
      const double lo = robot_->joint_lower()[j] + margin, hi = robot_->joint_upper()[j] - margin;
      EXPECT_GE(cmd.q_des[j], lo - 1e-5);
      EXPECT_LE(cmd.q_des[j], hi + 1e-5);
      const double step = std::abs(cmd.q_des[j] - prev.q_des[j]);
      EXPECT_LE(step, config_.max_joint_step_rad() + 1e-5);
      range_bound += std::abs(cmd.q_des[j] - lo) < 1e-4 || std::abs(cmd.q_des[j] - hi) < 1e-4;
      step_bound += std::abs(step - config_.max_joint_step_rad()) < 1e-4;
      const double q = robot_->init_pos()[j];  // the synthetic state
      EXPECT_LE(std::abs(cmd.kp[j] * (cmd.q_des[j] - q)), robot_->torque_limit()[j] * (1 + 1e-5));
      EXPECT_EQ(cmd.tau_ff[j], 0.0f);
    }
    prev = cmd;
  }
  // The limits did the work (the policy asked for far more), and the
  // counters say so: every policy tick had a step-limited joint.
  EXPECT_GT(step_bound, 100);
  EXPECT_GT(gw_->counters().policy_ticks, 100);
  EXPECT_EQ(gw_->counters().step_limited_ticks, gw_->counters().policy_ticks);
  EXPECT_GT(gw_->counters().reach_limited_ticks, 0);
  // They count the latest engagement, as policy_ticks does.
  Engage();
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(Step(&cmd));
  EXPECT_EQ(gw_->counters().policy_ticks, 10);
  EXPECT_EQ(gw_->counters().step_limited_ticks, 10);
  EXPECT_LE(gw_->counters().reach_limited_ticks, 10);
}

TEST_F(Gateway, APolicyInsideTheCommandLimitsIsNotCountedAsLimited) {
  // A policy that holds the init pose (the pose the standby ramp ends on and
  // the synthetic measured one) under the L7 env's DEFAULT_POSE offset.
  const auto layouts = BuildObsLayouts(env_, robot_->num_joints(), robot_->num_keypoints());
  std::vector<float> hold(robot_->num_joints());
  for (int j = 0; j < robot_->num_joints(); ++j) {
    hold[j] = static_cast<float>(ActionForJointTarget(env_.action(), *robot_, j, robot_->init_pos()[j], nullptr));
  }
  Make(std::make_unique<FixedActionPolicy>(layouts.student.dim(), hold));
  Engage();
  heft_lcm::robot_command_t cmd;
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(Step(&cmd));
  EXPECT_GE(gw_->counters().policy_ticks, 50);
  EXPECT_EQ(gw_->counters().step_limited_ticks, 0);
  EXPECT_EQ(gw_->counters().reach_limited_ticks, 0);
}

TEST_F(Gateway, ACommandWithACorruptedCrcIsNeverSendable) {
  Step();
  heft_lcm::robot_command_t cmd;
  ASSERT_TRUE(Step(&cmd));
  std::string why;
  EXPECT_TRUE(CommandSendable(cmd, robot_->num_joints(), &why)) << why;
  auto bad = cmd;
  bad.q_des[4] += 0.5f;  // changed after sealing
  EXPECT_FALSE(CommandSendable(bad, robot_->num_joints(), &why));
  EXPECT_NE(why.find("CRC"), std::string::npos) << why;
  bad = cmd;
  bad.crc ^= 1;
  EXPECT_FALSE(CommandSendable(bad, robot_->num_joints(), &why));
  SealCommand(bad);
  EXPECT_TRUE(CommandSendable(bad, robot_->num_joints(), &why));
}

TEST_F(Gateway, BadConfigsAndPoliciesAreClearErrors) {
  config_.set_tick_hz(100);
  EXPECT_NE(testing::ErrorOf([&] { Make(); }).find("tick_hz: 100 Hz differs from the student's control rate 50 Hz"),
            std::string::npos);
  config_.set_tick_hz(50);
  const auto layouts = BuildObsLayouts(env_, robot_->num_joints(), robot_->num_keypoints());
  EXPECT_NE(testing::ErrorOf([&] { LoadTeleopPolicy("/nonexistent/student.policy", *robot_, layouts.student); })
                .find("/nonexistent/student.policy"),
            std::string::npos);
  testing::TempDir dir;
  const std::string path = dir.File("bad.textproto");
  {
    std::FILE* f = std::fopen(path.c_str(), "w");
    std::fputs("robot: \"l7\"\nstale_state_ms: -5\n", f);
    std::fclose(f);
  }
  EXPECT_NE(testing::ErrorOf([&] { LoadTeleopConfig(path); }).find("field stale_state_ms: -5"), std::string::npos);
}

// Paths in a teleop config are relative to the file (as a train config's
// env), so a shipped config finds its policy from any working directory.
TEST(TeleopConfig, PolicyAndEnvConfigPathsAreRelativeToTheConfigFile) {
  testing::TempDir dir;
  const std::string path = dir.File("teleop/g1.textproto");
  std::filesystem::create_directories(dir.File("teleop"));
  std::ofstream(path) << "robot: \"g1\"\npolicy: \"../policies/student.policy\"\nenv_config: \"../env/g1.textproto\"\n";
  const config::TeleopConfig c = LoadTeleopConfig(path);
  EXPECT_EQ(c.policy(), dir.File("policies/student.policy"));
  EXPECT_EQ(c.env_config(), dir.File("env/g1.textproto"));
  // Absolute paths and the built-in follower stay as written.
  std::ofstream(path) << "robot: \"g1\"\npolicy: \"/abs/student.policy\"\n";
  EXPECT_EQ(LoadTeleopConfig(path).policy(), "/abs/student.policy");
  std::ofstream(path) << "robot: \"g1\"\n";
  EXPECT_EQ(LoadTeleopConfig(path).policy(), "builtin:reference");
  EXPECT_EQ(LoadTeleopConfig(path).env_config(), "");
  std::ofstream(path) << "robot: \"g1\"\npolicy: \"\"\n";
  EXPECT_NE(testing::ErrorOf([&] { LoadTeleopConfig(path); }).find("field policy: empty"), std::string::npos);
  std::ofstream(path) << "robot: \"g1\"\npolicy: \"builtin:dance\"\n";
  EXPECT_NE(testing::ErrorOf([&] { LoadTeleopConfig(path); }).find(path + ": field policy: 'builtin:dance'"),
            std::string::npos);
}

TEST_F(Gateway, DampingRequestsAreHonoredWhateverTheirSeqAndPassiveIsRefusedFromPolicy) {
  Engage();
  StepFor(0.2);
  auto r = Request(heft_lcm::mode_request_t::PASSIVE);
  gw_->OnModeRequest(r, now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kPolicy);
  EXPECT_NE(gw_->counters().last_rejection.find("not from policy"), std::string::npos);
  r = Request(heft_lcm::mode_request_t::DAMPING);
  r.seq = -5;                            // replayed
  r.timestamp_us = now_ - 60'000'000;    // a minute old
  EXPECT_TRUE(gw_->OnModeRequest(r, now_));
  EXPECT_EQ(gw_->mode(), TeleopMode::kDamping);
  // Sources have their own sequences: another source's low seq is fine.
  auto other = Request(heft_lcm::mode_request_t::PASSIVE);
  other.seq = 1;
  other.source = "console-2";
  gw_->OnModeRequest(other, now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kPassive) << gw_->counters().last_rejection;
}

TEST_F(Gateway, AfterAVrGapPolicyWaitsForAWholeWindowOfFreshFrames) {
  Engage();
  StepFor(0.2);
  feed_vr_ = false;
  StepFor(1.0);
  ASSERT_EQ(gw_->mode(), TeleopMode::kStandby);
  StepFor(config_.standby_ramp_s());
  // The stream restarts from seq 0 (a new replay): accepted after the gap.
  vr_seq_ = 0;
  feed_vr_ = true;
  StepFor(0.1);  // 5 fresh frames: not enough for 16 future + 8 past + now
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::POLICY), now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kStandby);
  EXPECT_NE(gw_->counters().last_rejection.find("the reference window holds 5 fresh frames of 25"), std::string::npos)
      << gw_->counters().last_rejection;
  StepFor(0.4);
  gw_->OnModeRequest(Request(heft_lcm::mode_request_t::POLICY), now_);
  EXPECT_EQ(gw_->mode(), TeleopMode::kPolicy) << gw_->counters().last_rejection;
  EXPECT_EQ(gw_->counters().vr_rejected, 0);
}

TEST_F(Gateway, ARestartedRobotIsAcceptedAfterAGapButNotARepeatedTickWhileFresh) {
  Step();
  auto s = State();
  gw_->OnRobotState(s, now_);
  s.tick = 1;
  gw_->OnRobotState(s, now_ + 1000);
  EXPECT_EQ(gw_->counters().state_rejected, 1);
  // 100 ms later (stale), the robot restarted: tick 1 is accepted.
  gw_->OnRobotState(s, now_ + 100000);
  EXPECT_EQ(gw_->counters().state_rejected, 1);
}

TEST_F(Gateway, LateAndFullBodyVrFramesAreRejected) {
  Step();
  auto f = Vr();
  f.seq = 1000;
  f.timestamp_us = now_ - 400000;  // 400 ms old on arrival (limit 250 ms)
  gw_->OnVrFrame(f, now_);
  EXPECT_NE(gw_->counters().last_rejection.find("400.0 ms old on arrival"), std::string::npos)
      << gw_->counters().last_rejection;
  f = Vr();
  f.seq = 1001;
  f.timestamp_us = now_ + 10;
  f.source = heft_lcm::vr_frame_t::SOURCE_BODY;
  gw_->OnVrFrame(f, now_);
  EXPECT_NE(gw_->counters().last_rejection.find("not supported"), std::string::npos) << gw_->counters().last_rejection;
  EXPECT_EQ(gw_->counters().vr_rejected, 2);
}

}  // namespace
}  // namespace heft

namespace heft {
namespace {

// The gateway takes heft's ONNX export of a student as it takes the .policy
// file (DeployablePolicy::Load reads either), for the robot it was trained
// on only.
TEST(TeleopPolicyFile, AnOnnxExportOfTheShippedStudentDrivesG1AndIsRefusedForL7) {
  const std::string student = SourcePath("models/g1/policies/student.policy");
  testing::TempDir dir;
  const std::string onnx = dir.File("student.onnx");
  WriteOnnxPolicy(onnx, OnnxPolicyFromCheckpoint(ReadCheckpoint(student), student));
  auto g1 = RobotModel::Load(testing::RobotSpec("g1"));
  const auto g1_env = LoadEnvConfig(SourcePath("configs/env/g1_tracking_cpu.textproto"));
  const auto g1_layouts = BuildObsLayouts(g1_env, g1->num_joints(), g1->num_keypoints());
  auto policy = LoadTeleopPolicy(onnx, *g1, g1_layouts.student);
  EXPECT_EQ(policy->observation_dim(), g1_layouts.student.dim());
  EXPECT_NE(policy->Describe().find("student.onnx"), std::string::npos) << policy->Describe();
  ASSERT_NE(policy->trained_env(), nullptr);
  std::vector<float> obs(policy->observation_dim(), 0.1f), action(g1->num_joints(), 0.0f);
  policy->Act(obs.data(), action.data());
  for (float a : action) EXPECT_TRUE(std::isfinite(a));

  auto l7 = RobotModel::Load(testing::RobotSpec("l7"));
  const auto l7_layouts =
      BuildObsLayouts(LoadEnvConfig(SourcePath("configs/env/l7_tracking.textproto")), l7->num_joints(),
                      l7->num_keypoints());
  const std::string err = testing::ErrorOf([&] { LoadTeleopPolicy(onnx, *l7, l7_layouts.student); });
  EXPECT_NE(err.find("a policy for robot 'g1', the gateway drives 'l7'"), std::string::npos) << err;
}

}  // namespace
}  // namespace heft

namespace heft {
namespace {

// What the gateway hands a policy, recorded on the way through.
class RecordingPolicy final : public TeleopPolicy {
 public:
  explicit RecordingPolicy(std::unique_ptr<TeleopPolicy> inner) : inner_(std::move(inner)) {}
  int observation_dim() const override { return inner_->observation_dim(); }
  void Act(const float* obs, float* action) override {
    inner_->Act(obs, action);
    obs_.emplace_back(obs, obs + observation_dim());
    actions_.emplace_back(action, action + 29);
  }
  std::string Describe() const override { return inner_->Describe(); }
  const PeerDeployment* peer() const override { return inner_->peer(); }
  std::vector<std::vector<float>> obs_, actions_;

 private:
  std::unique_ptr<TeleopPolicy> inner_;
};

// A peer's ONNX policy on the gateway (tests/rl/onnx_reference.py's probe:
// its actions are its inputs 0..28): BeyondMimic's observation (command,
// anchor orientation, base angular velocity, joint_pos_rel, joint_vel_rel,
// last_action) from the measured state and the retargeted VR reference, the
// peer's gains (kp 99.1, kd 6.3) and action mapping (q* = offset + scale *
// a) in POLICY, the RobotSpec's standby gains before it; from the ONNX
// metadata, the deploy.yaml, and a deploy.yaml with another offset and
// scale. The robot's IMU faces 1.2 rad away from the VR world (the heading
// is aligned at engage), and every 7th VR frame is dropped (the reference
// is held, and its joint velocities go by the VR stamps).
TEST(TeleopPeerPolicy, APeerOnnxRunsWithItsOwnObservationGainsAndActionMapping) {
  testing::TempDir dir;
  const std::string script = SourcePath("tests/rl/onnx_reference.py");
  ASSERT_EQ(std::system(("/usr/bin/python3 " + script + " make-probe " + dir.path()).c_str()), 0)
      << "needs Debian's python3-onnx and python3-numpy (scripts/setup)";
  auto g1 = RobotModel::Load(testing::RobotSpec("g1"));
  const int nj = g1->num_joints();
  const auto env = LoadEnvConfig(SourcePath("configs/env/g1_tracking_cpu.textproto"));
  const auto layouts = BuildObsLayouts(env, nj, g1->num_keypoints());
  auto specs = SlowWalkSpecs(1, 5);
  specs[0].duration_s = 6.0;
  const Clip clip = GenerateMotion(*g1, specs[0]);
  const VrTrackerMap trackers = MakeVrTrackerMap(*g1, clip);
  // The probe's deploy.yaml with a default pose (and action offset) of
  // 0.1 rad and an action scale of 0.5.
  std::string scaled;
  {
    std::ifstream in(dir.File("deploy.yaml"));
    scaled.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    std::string zeros, tenths;
    for (int j = 0; j < nj; ++j) {
      zeros += j ? ", 0.0" : "0.0";
      tenths += j ? ", 0.1" : "0.1";
    }
    for (size_t at; (at = scaled.find("[" + zeros + "]")) != std::string::npos;) {
      scaled.replace(at, zeros.size() + 2, "[" + tenths + "]");
    }
    ASSERT_NE(scaled.find("    scale: 1.0"), std::string::npos);
    scaled.replace(scaled.find("    scale: 1.0"), 14, "    scale: 0.5");
    std::ofstream(dir.File("deploy_scaled.yaml")) << scaled;
  }
  struct Case {
    std::string deploy;
    double offset, scale;
  };
  for (const Case& tc : {Case{"", 0.0, 1.0}, Case{dir.File("deploy.yaml"), 0.0, 1.0},
                        Case{dir.File("deploy_scaled.yaml"), 0.1, 0.5}}) {
    SCOPED_TRACE(tc.deploy.empty() ? "ONNX metadata" : tc.deploy);
    config::TeleopConfig config;
    config.set_robot("g1");
    // The probe is no controller: let its targets and the velocities of a
    // robot that jumps to them through.
    config.set_max_joint_step_rad(10.0);
    config.set_max_joint_vel_rps(1000.0);
    auto recording = std::make_unique<RecordingPolicy>(
        LoadTeleopPolicy(dir.File("probe.onnx"), *g1, layouts.student, tc.deploy));
    RecordingPolicy* rec = recording.get();
    ASSERT_NE(rec->peer(), nullptr);
    TeleopGateway gw(config, g1, env, std::move(recording));
    EXPECT_NE(gw.Describe().find("peer observation 154 inputs"), std::string::npos) << gw.Describe();
    EXPECT_EQ(gw.reference_delay_ticks(), 0) << "a peer sees the current frame: no future steps";

    int64_t now = kStart, tick = 0, vr_seq = 0, request_seq = 0;
    int64_t stamp = 0, previous_stamp = 0;  // of the newest VR frame sent, and of the one before
    bool fed = false;
    std::vector<float> q(g1->init_pos().begin(), g1->init_pos().end()), dq(nj, 0.0f);
    const float gyro[3] = {0.05f, -0.1f, 0.2f};
    const Quat imu = YawQuat(1.2);
    heft_lcm::robot_command_t cmd;
    auto step = [&] {
      now += kTickUs;
      heft_lcm::robot_state_t s{};
      s.tick = ++tick;
      s.timestamp_us = now;
      s.num_joints = nj;
      s.q = q;
      s.dq = dq;
      s.tau_est.assign(nj, 0.0f);
      s.imu_quat[0] = static_cast<float>(imu.w());
      s.imu_quat[3] = static_cast<float>(imu.z());
      for (int c = 0; c < 3; ++c) s.imu_gyro[c] = gyro[c];
      s.imu_acc[2] = 9.81f;
      gw.OnRobotState(s, now - 1000);
      fed = tick % 7 != 3;
      if (fed) {
        gw.OnVrFrame(ClipVrFrame(clip, trackers, static_cast<int>(vr_seq), vr_seq, now), now - 2000);
        ++vr_seq;
        previous_stamp = stamp;
        stamp = now;
      }
      return gw.Tick(now, &cmd);
    };
    auto request = [&](int8_t mode) {
      heft_lcm::mode_request_t r{};
      r.timestamp_us = now;
      r.seq = ++request_seq;
      r.mode = mode;
      r.source = "test";
      gw.OnModeRequest(r, now);
    };
    ASSERT_TRUE(step());
    request(heft_lcm::mode_request_t::STANDBY);
    ASSERT_EQ(gw.mode(), TeleopMode::kStandby);
    ASSERT_TRUE(step());
    EXPECT_NEAR(cmd.kp[0], g1->kp()[0] * g1->spec().standby_kp_scale(), 1e-3) << "standby keeps heft's gains";
    for (int i = 0; i < 110; ++i) step();
    request(heft_lcm::mode_request_t::POLICY);
    ASSERT_EQ(gw.mode(), TeleopMode::kPolicy) << gw.counters().last_rejection;
    const int kTicks = 40;
    int checked_targets = 0, held = 0;
    for (int t = 0; t < kTicks; ++t) {
      ASSERT_TRUE(step());
      ASSERT_EQ(static_cast<int>(rec->obs_.size()), t + 1);
      const std::vector<float>& o = rec->obs_.back();
      const std::vector<float>& a = rec->actions_.back();
      held += fed ? 0 : 1;
      for (int j = 0; j < nj; ++j) {
        EXPECT_NEAR(cmd.kp[j], 99.1f, 1e-4);
        EXPECT_NEAR(cmd.kd[j], 6.3f, 1e-4);
        ASSERT_NEAR(a[j], o[j], 2e-5) << "the probe's actions are the command's joint positions";
        // joint_pos_rel (around the default pose) and joint_vel_rel: the
        // measured state.
        ASSERT_NEAR(o[67 + j], q[j] - tc.offset, 1e-6) << "tick " << t << " joint " << j;
        ASSERT_NEAR(o[96 + j], dq[j], 1e-6) << "tick " << t << " joint " << j;
        // last_action: the previous tick's raw output, zero at engage.
        ASSERT_NEAR(o[125 + j], t == 0 ? 0.0f : rec->actions_[t - 1][j], 1e-6) << "tick " << t << " joint " << j;
        // The command's velocity half: the reference's change over the
        // time between the VR stamps; zero while a frame is held.
        if (t > 0) {
          const float expected = fed ? (o[j] - rec->obs_[t - 1][j]) / ((stamp - previous_stamp) * 1e-6f) : 0.0f;
          ASSERT_NEAR(o[29 + j], expected, 2e-3) << "tick " << t << " joint " << j << (fed ? "" : " (held)");
        }
        // q* = offset + scale * a, where no command limit moved it.
        const double target = tc.offset + tc.scale * a[j];
        const double reach = g1->torque_limit()[j] / 99.1;
        const double lo = std::max<double>(q[j] - reach, g1->joint_lower()[j] + config.joint_limit_margin_rad());
        const double hi = std::min<double>(q[j] + reach, g1->joint_upper()[j] - config.joint_limit_margin_rad());
        if (target > lo && target < hi) {
          EXPECT_NEAR(cmd.q_des[j], target, 1e-5) << "tick " << t << " joint " << j;
          ++checked_targets;
        }
      }
      for (int k = 0; k < 3; ++k) ASSERT_NEAR(o[64 + k], gyro[k], 1e-6);
      // The anchor orientation: a rotation's first two columns (unit, orthogonal).
      const float* r = o.data() + 58;
      EXPECT_NEAR(r[0] * r[0] + r[2] * r[2] + r[4] * r[4], 1.0f, 1e-4);
      EXPECT_NEAR(r[0] * r[1] + r[2] * r[3] + r[4] * r[5], 0.0f, 1e-4);
      // The robot follows its commands perfectly, with a velocity to read.
      for (int j = 0; j < nj; ++j) {
        dq[j] = (cmd.q_des[j] - q[j]) / 0.02f;
        q[j] = cmd.q_des[j];
      }
    }
    EXPECT_GT(held, 3);
    EXPECT_GT(checked_targets, kTicks * nj * 3 / 4);
    // The heading is aligned at engage, and the robot stands where the
    // reference walks from, so its torso faces the reference's: R00 and R11
    // near 1 (without the alignment, cos 1.2 = 0.36).
    EXPECT_GT(rec->obs_[0][58], 0.9f);
    EXPECT_GT(rec->obs_[0][61], 0.9f);
    EXPECT_EQ(gw.counters().policy_ticks, kTicks);
  }
}

// A peer deployment the gateway cannot serve is refused at load, naming
// why: a deploy.yaml for heft's own policy, terms that read the base's
// position (nothing estimates it on the robot), a control rate other than
// the tick's, a policy for another robot.
TEST(TeleopPeerPolicy, DeploymentsTheGatewayCannotServeAreRefusedByName) {
  testing::TempDir dir;
  const std::string script = SourcePath("tests/rl/onnx_reference.py");
  ASSERT_EQ(std::system(("/usr/bin/python3 " + script + " make-probe " + dir.path()).c_str()), 0);
  auto g1 = RobotModel::Load(testing::RobotSpec("g1"));
  const auto env = LoadEnvConfig(SourcePath("configs/env/g1_tracking_cpu.textproto"));
  const auto layouts = BuildObsLayouts(env, g1->num_joints(), g1->num_keypoints());
  const std::string student = SourcePath("models/g1/policies/student.policy");
  std::string err = testing::ErrorOf([&] { LoadTeleopPolicy(student, *g1, layouts.student, dir.File("deploy.yaml")); });
  EXPECT_NE(err.find("is for a peer's ONNX policy"), std::string::npos) << err;
  EXPECT_NE(err.find("not an ONNX file"), std::string::npos) << err;

  std::string yaml;
  {
    std::ifstream in(dir.File("deploy.yaml"));
    yaml.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir.File(name)) << text;
    return dir.File(name);
  };
  config::TeleopConfig config;
  config.set_robot("g1");
  // motion_anchor_pos_b in place of base_ang_vel (3 inputs each).
  std::string pos = yaml;
  pos.replace(pos.find("base_ang_vel: {clip: null, scale: [1.0, 1.0, 1.0], history_length: 1}"),
              std::string("base_ang_vel: {clip: null, scale: [1.0, 1.0, 1.0], history_length: 1}").size(),
              "motion_anchor_pos_b: {history_length: 1}");
  const std::string pos_yaml = write("deploy_pos.yaml", pos);
  err = testing::ErrorOf([&] {
    TeleopGateway gw(config, g1, env, LoadTeleopPolicy(dir.File("probe.onnx"), *g1, layouts.student, pos_yaml));
  });
  EXPECT_NE(err.find("observation terms motion_anchor_pos_b read the base's world position"), std::string::npos)
      << err;
  // A 100 Hz policy on the 50 Hz gateway.
  std::string fast = yaml;
  fast.replace(fast.find("step_dt: 0.02"), std::string("step_dt: 0.02").size(), "step_dt: 0.01");
  const std::string fast_yaml = write("deploy_fast.yaml", fast);
  err = testing::ErrorOf([&] {
    TeleopGateway gw(config, g1, env, LoadTeleopPolicy(dir.File("probe.onnx"), *g1, layouts.student, fast_yaml));
  });
  EXPECT_NE(err.find("differs from the peer policy's control rate 100 Hz (step_dt 0.01 in " + fast_yaml),
            std::string::npos)
      << err;
  // A G1 peer policy on the L7 gateway: its joints are not L7's.
  auto l7 = RobotModel::Load(testing::RobotSpec("l7"));
  const auto l7_layouts = BuildObsLayouts(LoadEnvConfig(SourcePath("configs/env/l7_tracking.textproto")),
                                          l7->num_joints(), l7->num_keypoints());
  err = testing::ErrorOf([&] { LoadTeleopPolicy(dir.File("probe.onnx"), *l7, l7_layouts.student); });
  EXPECT_NE(err.find("probe.onnx: metadata_props 'joint_names': the joint order differs from l7's RobotSpec"),
            std::string::npos)
      << err;
}

}  // namespace
}  // namespace heft

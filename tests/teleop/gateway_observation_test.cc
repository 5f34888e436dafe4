// The gateway's student observation against training's: a TrackingEnv
// rollout's measured state is fed to the gateway tick by tick, both run the
// same action sequence, and the proprioceptive blocks the student sees
// (boot indicator, gyro, gravity, joint position and velocity histories,
// previous actions) must be the same numbers, from the first policy tick
// (the padded history) through the end of the boot period and beyond.
#include <cmath>
#include <memory>
#include <vector>

#include <gtest/gtest.h>

#include "heft/common/math.h"
#include "heft/common/paths.h"
#include "heft/motion/builtin_clips.h"
#include "heft/sim/env_config.h"
#include "heft/sim/vector_env.h"
#include "heft/teleop/gateway.h"
#include "heft/teleop/vr_stream.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

// Records every observation and answers with a fixed action sequence.
class RecordingPolicy final : public TeleopPolicy {
 public:
  RecordingPolicy(int dim, int nq) : dim_(dim), nq_(nq) {}
  int observation_dim() const override { return dim_; }
  void Act(const float* obs, float* action) override {
    seen.emplace_back(obs, obs + dim_);
    const auto a = Action(static_cast<int>(seen.size()) - 1, nq_);
    std::copy(a.begin(), a.end(), action);
  }
  std::string Describe() const override { return "recording (test)"; }
  static std::vector<float> Action(int k, int nq) {
    std::vector<float> a(nq);
    for (int j = 0; j < nq; ++j) a[j] = static_cast<float>(0.05 * std::sin(0.3 * k + j));
    return a;
  }
  std::vector<std::vector<float>> seen;

 private:
  int dim_, nq_;
};

TEST(GatewayObservation, ProprioceptiveBlocksEqualTrainingsForTheSameStatesAndActions) {
  auto robot = RobotModel::Load(testing::RobotSpec("l7"));
  config::EnvConfig env = LoadEnvConfig(SourcePath("configs/env/l7_tracking.textproto"));
  env.set_num_envs(1);
  env.mutable_randomization()->set_enabled(false);
  env.mutable_observation_noise()->set_enabled(false);
  env.mutable_payload()->set_enabled(false);
  env.mutable_pd()->set_gain_set(config::PdConfig::STANDBY);
  const Clip clip = MakeSquatSwayClip(*robot, 4.0);
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(clip));
  VectorEnv venv(env, robot, motions);
  venv.set_auto_reset(false);
  venv.ResetEnv(0, 0, 0);
  const ObsLayout& layout = venv.layouts().student;
  const int nq = robot->num_joints();

  config::TeleopConfig tc;
  tc.set_robot("l7");
  auto recording = std::make_unique<RecordingPolicy>(layout.dim(), nq);
  RecordingPolicy* policy = recording.get();
  TeleopGateway gw(tc, robot, env, std::move(recording));

  // The measured state the env's actor saw (its newest history frame),
  // as the robot would report it.
  const ActorOffsets offsets = ActorOffsets::From(layout);
  int64_t tick = 0;
  auto state_of = [&](const float* obs) {
    heft_lcm::robot_state_t s{};
    s.tick = ++tick;
    s.num_joints = nq;
    s.q.assign(obs + offsets.joint_pos, obs + offsets.joint_pos + nq);
    s.dq.assign(obs + offsets.joint_vel, obs + offsets.joint_vel + nq);
    s.tau_est.assign(nq, 0.0f);
    const Vec3 g(obs[offsets.gravity], obs[offsets.gravity + 1], obs[offsets.gravity + 2]);
    // Any orientation whose projected gravity is g (yaw does not reach these blocks).
    const Quat q = Quat::FromTwoVectors(g.normalized(), Vec3(0, 0, -1));
    s.imu_quat[0] = static_cast<float>(q.w());
    s.imu_quat[1] = static_cast<float>(q.x());
    s.imu_quat[2] = static_cast<float>(q.y());
    s.imu_quat[3] = static_cast<float>(q.z());
    for (int c = 0; c < 3; ++c) s.imu_gyro[c] = obs[offsets.gyro + c];
    s.imu_acc[2] = 9.81f;
    return s;
  };
  ASSERT_EQ(env.observation().proprio_history_steps(0), 0) << "the first history step is the newest frame";

  // Engage: standby on the reset state, VR frames from the clip.
  const VrTrackerMap trackers = MakeVrTrackerMap(*robot, clip);
  int64_t now = 1'700'000'000'000'000, seq = 0;
  heft_lcm::robot_command_t cmd;
  auto feed = [&](const heft_lcm::robot_state_t& s) {
    now += 20000;
    gw.OnRobotState(s, now - 1000);
    gw.OnVrFrame(ClipVrFrame(clip, trackers, 0, seq, now - 2000), now - 2000);
    ++seq;
  };
  feed(state_of(venv.student_obs()));
  gw.Tick(now, &cmd);
  heft_lcm::mode_request_t r{};
  r.timestamp_us = now;
  r.seq = 1;
  r.mode = heft_lcm::mode_request_t::STANDBY;
  gw.OnModeRequest(r, now);
  for (int i = 0; i < 110; ++i) {
    feed(state_of(venv.student_obs()));
    gw.Tick(now, &cmd);
  }
  r.seq = 2;
  r.mode = heft_lcm::mode_request_t::POLICY;
  r.timestamp_us = now;
  gw.OnModeRequest(r, now);
  ASSERT_EQ(gw.mode(), TeleopMode::kPolicy) << gw.counters().last_rejection;

  // Policy ticks k = 0..: the gateway sees the env's state after k steps;
  // both then apply action k.
  const int ticks = 30;  // past the 20-step boot period
  std::vector<std::vector<float>> trained;
  for (int k = 0; k < ticks; ++k) {
    trained.emplace_back(venv.student_obs(), venv.student_obs() + layout.dim());
    feed(state_of(venv.student_obs()));
    ASSERT_TRUE(gw.Tick(now, &cmd));
    ASSERT_EQ(static_cast<int>(policy->seen.size()), k + 1);
    const auto a = RecordingPolicy::Action(k, nq);
    venv.Step(a.data());
    ASSERT_FALSE(venv.terminated()[0]) << "step " << k;
  }
  for (const char* name : {"boot_indicator", "gyro_history", "gravity_history", "joint_pos_history",
                           "joint_vel_history", "previous_actions"}) {
    const ObsBlock& b = layout.Get(name);
    for (int k = 0; k < ticks; ++k) {
      for (int i = 0; i < b.dim; ++i) {
        // Gravity goes through a float quaternion on the wire.
        const double tol = std::string(name) == "gravity_history" ? 2e-6 : 0.0;
        ASSERT_NEAR(policy->seen[k][b.offset + i], trained[k][b.offset + i], tol)
            << name << "[" << i << "] at policy tick " << k;
      }
    }
  }
  // The boot indicator did flip, and the actions did reach the history.
  const ObsBlock& boot = layout.Get("boot_indicator");
  EXPECT_EQ(policy->seen[0][boot.offset], 1.0f);
  EXPECT_EQ(policy->seen[ticks - 1][boot.offset], 0.0f);
  const ObsBlock& prev = layout.Get("previous_actions");
  EXPECT_NE(policy->seen[ticks - 1][prev.offset], 0.0f);
}

// A robot whose IMU says it faces 90 degrees left of the VR world's
// heading: aligned at engage, the student's root orientation command is
// the reference's own (as training's episodes start facing the reference);
// unaligned, it would ask for a 90 degree turn.
TEST(GatewayObservation, TheHeadingIsAlignedAtEngage) {
  auto robot = RobotModel::Load(testing::RobotSpec("l7"));
  const config::EnvConfig env = LoadEnvConfig(SourcePath("configs/env/l7_tracking.textproto"));
  const ObsLayout layout = BuildObsLayouts(env, robot->num_joints(), robot->num_keypoints()).student;
  const Clip clip = MakeStandingClip(*robot, 4.0);
  const VrTrackerMap trackers = MakeVrTrackerMap(*robot, clip);
  const int nq = robot->num_joints();
  const ActorOffsets offsets = ActorOffsets::From(layout);
  int step0 = -1;
  for (int i = 0; i < env.observation().student_reference_steps_size(); ++i) {
    if (env.observation().student_reference_steps(i) == 0) step0 = i;
  }
  ASSERT_GE(step0, 0);
  auto run = [&](bool align) {
    config::TeleopConfig tc;
    tc.set_robot("l7");
    tc.set_align_heading_at_engage(align);
    auto recording = std::make_unique<RecordingPolicy>(layout.dim(), nq);
    RecordingPolicy* policy = recording.get();
    TeleopGateway gw(tc, robot, env, std::move(recording));
    int64_t now = 1'700'000'000'000'000, tick = 0, seq = 0;
    const Quat yawed = YawQuat(M_PI / 2);
    heft_lcm::robot_command_t cmd;
    auto step = [&] {
      now += 20000;
      heft_lcm::robot_state_t s{};
      s.tick = ++tick;
      s.num_joints = nq;
      s.q.assign(robot->init_pos().begin(), robot->init_pos().end());
      s.dq.assign(nq, 0.0f);
      s.tau_est.assign(nq, 0.0f);
      s.imu_quat[0] = static_cast<float>(yawed.w());
      s.imu_quat[3] = static_cast<float>(yawed.z());
      s.imu_acc[2] = 9.81f;
      gw.OnRobotState(s, now - 1000);
      gw.OnVrFrame(ClipVrFrame(clip, trackers, static_cast<int>(seq), seq, now - 2000), now - 2000);
      ++seq;
      gw.Tick(now, &cmd);
    };
    step();
    heft_lcm::mode_request_t r{};
    r.timestamp_us = now;
    r.seq = 1;
    r.mode = heft_lcm::mode_request_t::STANDBY;
    gw.OnModeRequest(r, now);
    for (int i = 0; i < 110; ++i) step();
    r.seq = 2;
    r.timestamp_us = now;
    r.mode = heft_lcm::mode_request_t::POLICY;
    gw.OnModeRequest(r, now);
    EXPECT_EQ(gw.mode(), TeleopMode::kPolicy) << gw.counters().last_rejection;
    for (int i = 0; i < 3; ++i) step();
    const float* rot = policy->seen.back().data() + offsets.ref.root_rot + 6 * step0;
    return std::vector<float>(rot, rot + 6);
  };
  // rot6d = the first two columns of the rotation: identity is 1 0 0 0 1 0.
  const auto aligned = run(true);
  EXPECT_NEAR(aligned[0], 1.0, 0.05);
  EXPECT_NEAR(aligned[4], 1.0, 0.05);
  const auto unaligned = run(false);
  EXPECT_NEAR(unaligned[0], 0.0, 0.05);  // a 90 degree yaw error
  EXPECT_NEAR(std::abs(unaligned[1]), 1.0, 0.05);
}

}  // namespace
}  // namespace heft

#include "heft/sim/vector_env.h"

#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/motion/builtin_clips.h"
#include "heft/robot/pd_controller.h"
#include "tests/sim/sim_test_util.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

using testing::ActionsFor;
using testing::ErrorOf;
using testing::LoadRobot;
using testing::QuietConfig;

// Everything on: randomization, pushes, noise, payload at full progress,
// policy gains (robots fall, so resets happen), failure-weighted sampling.
config::EnvConfig BusyConfig(const RobotModel& robot, int threads) {
  auto c = DefaultEnvConfig(robot.spec_path());
  c.set_num_envs(6);
  c.set_num_threads(threads);
  c.set_seed(1234);
  c.set_initial_progress(1.0);
  c.mutable_randomization()->mutable_push_interval_s()->set_min(0.1);
  c.mutable_randomization()->mutable_push_interval_s()->set_max(0.3);
  c.mutable_payload()->set_window_s(0.5);
  return c;
}

struct Snapshot {
  std::vector<float> student, teacher, privileged, critic, reward, terms;
  std::vector<uint8_t> terminated, truncated;
  int episodes_ended = 0;
};

Snapshot RunBusyEnv(int threads) {
  auto robot = LoadRobot("g1");
  VectorEnv env(BusyConfig(*robot, threads), robot, testing::StandAndSway(*robot, 3.0));
  env.Reset();
  Rng rng(99, 0);
  std::vector<float> actions(static_cast<size_t>(env.num_envs()) * 29);
  Snapshot s;
  auto append = [](std::vector<float>& v, const float* p, size_t n) { v.insert(v.end(), p, p + n); };
  for (int t = 0; t < 120; ++t) {
    for (auto& a : actions) a = static_cast<float>(rng.Uniform(-1.0, 1.0));
    env.Step(actions.data());
    const size_t n = env.num_envs();
    append(s.student, env.student_obs(), n * env.layouts().student.dim());
    append(s.teacher, env.teacher_obs(), n * env.layouts().teacher.dim());
    append(s.privileged, env.privileged_obs(), n * env.layouts().privileged.dim());
    append(s.critic, env.critic_obs(), n * env.layouts().critic.dim());
    append(s.reward, env.rewards(), n);
    append(s.terms, env.reward_terms(), n * kNumRewardTerms);
    s.terminated.insert(s.terminated.end(), env.terminated(), env.terminated() + n);
    s.truncated.insert(s.truncated.end(), env.truncated(), env.truncated() + n);
    for (size_t i = 0; i < n; ++i) s.episodes_ended += env.terminated()[i] + env.truncated()[i];
  }
  return s;
}

bool BitEqual(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

TEST(VectorEnv, ResultsAreBitIdenticalWhateverTheThreadCount) {
  const Snapshot one = RunBusyEnv(1);
  // The run must exercise resets, or the comparison proves little.
  ASSERT_GT(one.episodes_ended, 6);
  for (int threads : {2, 3}) {
    const Snapshot other = RunBusyEnv(threads);
    EXPECT_TRUE(BitEqual(one.student, other.student)) << threads;
    EXPECT_TRUE(BitEqual(one.teacher, other.teacher)) << threads;
    EXPECT_TRUE(BitEqual(one.privileged, other.privileged)) << threads;
    EXPECT_TRUE(BitEqual(one.critic, other.critic)) << threads;
    EXPECT_TRUE(BitEqual(one.reward, other.reward)) << threads;
    EXPECT_TRUE(BitEqual(one.terms, other.terms)) << threads;
    EXPECT_EQ(one.terminated, other.terminated) << threads;
    EXPECT_EQ(one.truncated, other.truncated) << threads;
  }
}

TEST(VectorEnv, DifferentSeedsGiveDifferentRollouts) {
  auto robot = LoadRobot("g1");
  auto c1 = BusyConfig(*robot, 1), c2 = BusyConfig(*robot, 1);
  c2.set_seed(4321);
  VectorEnv a(c1, robot, testing::StandAndSway(*robot, 3.0)), b(c2, robot, testing::StandAndSway(*robot, 3.0));
  a.Reset();
  b.Reset();
  const size_t n = a.num_envs() * a.layouts().privileged.dim();
  EXPECT_NE(std::memcmp(a.privileged_obs(), b.privileged_obs(), n * sizeof(float)), 0);
}

TEST(VectorEnv, ReplacedMotionsAreTrackedAfterAReset) {
  auto robot = LoadRobot("g1");
  auto c = QuietConfig(*robot, 2);
  VectorEnv env(c, robot, testing::StandAndSway(*robot, 3.0));
  env.Reset();
  std::vector<float> actions(2 * 29, 0.0f);
  env.Step(actions.data());
  auto other = std::make_shared<MotionSet>();
  Clip squat = MakeSquatSwayClip(*robot, 2.0);
  squat.name = "other";
  other->Add(std::make_shared<Clip>(squat));
  env.ReplaceMotions(other);
  EXPECT_EQ(env.shared().motions->size(), 1u);
  // Stepping an env not reset since is refused; a masked-off one is fine.
  EXPECT_NE(ErrorOf([&] { env.Step(actions.data()); }).find("ReplaceMotions"), std::string::npos);
  env.ResetEnv(0, 0, 5);
  const uint8_t first[2] = {1, 0};
  env.Step(actions.data(), first);
  EXPECT_EQ(env.env(0).motion(), 0);
  EXPECT_EQ(env.env(0).frame(), 6);
  env.Reset();
  env.Step(actions.data());
  // Motions that do not fit the robot: an error, and the set stays.
  auto bad = std::make_shared<MotionSet>();
  Clip slow = MakeStandingClip(*robot, 1.0);
  slow.fps = 30.0;
  bad->Add(std::make_shared<Clip>(slow));
  EXPECT_NE(ErrorOf([&] { env.ReplaceMotions(bad); }).find("differs from the control rate"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { env.ReplaceMotions(std::make_shared<MotionSet>()); }).find("empty"), std::string::npos);
  EXPECT_EQ((*env.shared().motions)[0].name, "other");
  env.Step(actions.data());
}

TEST(VectorEnv, AMaskedStepAdvancesOnlyTheActiveEnvs) {
  auto robot = LoadRobot("g1");
  auto c = QuietConfig(*robot, 3);
  c.set_num_threads(2);
  VectorEnv masked(c, robot, testing::StandAndSway(*robot, 3.0)), all(c, robot, testing::StandAndSway(*robot, 3.0));
  for (VectorEnv* env : {&masked, &all}) {
    for (int i = 0; i < 3; ++i) env->ResetEnv(i, 1, 10);
  }
  std::vector<float> actions(3 * 29, 0.1f);
  const size_t dim = masked.layouts().critic.dim();
  const std::vector<float> idle_row(masked.critic_obs() + dim, masked.critic_obs() + 2 * dim);
  const uint8_t active[3] = {1, 0, 1};
  for (int t = 0; t < 5; ++t) {
    masked.Step(actions.data(), active);
    all.Step(actions.data());
  }
  EXPECT_EQ(masked.env(0).episode_step(), 5);
  EXPECT_EQ(masked.env(1).episode_step(), 0);
  EXPECT_EQ(masked.env(2).episode_step(), 5);
  // The idle env's row is as its reset wrote it; its reward and flags read 0.
  EXPECT_EQ(std::memcmp(masked.critic_obs() + dim, idle_row.data(), dim * sizeof(float)), 0);
  EXPECT_EQ(masked.rewards()[1], 0.0f);
  EXPECT_EQ(masked.terminated()[1], 0);
  EXPECT_EQ(masked.truncated()[1], 0);
  // Active envs compute exactly what an unmasked step computes.
  for (int i : {0, 2}) {
    EXPECT_EQ(std::memcmp(masked.critic_obs() + i * dim, all.critic_obs() + i * dim, dim * sizeof(float)), 0) << i;
    EXPECT_EQ(masked.rewards()[i], all.rewards()[i]) << i;
  }
}

TEST(VectorEnv, PdTorqueIsClampedAtTheTorqueLimit) {
  auto robot = LoadRobot("g1");
  auto c = QuietConfig(*robot);
  c.mutable_pd()->set_gain_set(config::PdConfig::POLICY);
  // One physics substep per control step, so the reported torque is the
  // first one after the reset (zero joint velocity, no damping term).
  c.set_physics_dt(c.control_dt());
  VectorEnv env(c, robot, testing::StandAndSway(*robot));
  env.Reset();
  env.env(0).Reset(0, 0, {});
  // Action +10 (the clip) on every joint: q* = default + scale * 10, far away.
  std::vector<float> a(29, 10.0f);
  env.Step(a.data());
  const auto& tau = env.env(0).last_torque();
  const mjData* d = env.env(0).data();
  for (int j = 0; j < 29; ++j) {
    const double limit = robot->torque_limit()[j];
    EXPECT_LE(std::abs(tau[j]), limit) << robot->joint_names()[j];
    // The command is 5-10 rad away; kp * error exceeds every limit.
    EXPECT_DOUBLE_EQ(tau[j], limit) << robot->joint_names()[j];
    EXPECT_DOUBLE_EQ(d->ctrl[robot->actuator_ids()[j]], limit);
  }
}

TEST(VectorEnv, ResetPutsTheRobotOnTheCleanReferenceFrame) {
  auto robot = LoadRobot("l7");
  auto motions = testing::StandAndSway(*robot);
  VectorEnv env(QuietConfig(*robot), robot, motions);
  env.env(0).Reset(1, 57, {});
  const FrameView f = ClipFrame(*(*motions)[1].clean, 57);
  const mjData* d = env.env(0).data();
  for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(d->qpos[robot->root_qpos_adr() + i], f.root_pos[i]);
  for (int j = 0; j < 29; ++j) {
    EXPECT_DOUBLE_EQ(d->qpos[robot->joint_qpos_adr()[j]], f.joint_pos[j]);
    EXPECT_DOUBLE_EQ(d->qvel[robot->joint_dof_adr()[j]], f.joint_vel[j]);
  }
  EXPECT_EQ(env.env(0).frame(), 57);
}

// HEFT's policy gains cannot hold a free-standing robot with no policy
// (configs/robots/*.textproto), so the hold uses the RobotSpec's standby
// gains (kp x 10, kd x sqrt(10)). L7 holds its init pose (HEFT's init_qpos);
// its default_pos (all zero, the action offset) is a deep crouch.
TEST(VectorEnv, EachRobotHoldsItsInitPoseUnderStandbyPdForFiveSeconds) {
  for (const char* name : {"g1", "l7"}) {
    auto robot = LoadRobot(name);
    VectorEnv env(QuietConfig(*robot), robot, testing::StandAndSway(*robot, 8.0));
    env.Reset();
    env.env(0).Reset(0, 0, {});
    const std::vector<float> a = ActionsFor(*robot, robot->init_pos().data());
    for (int t = 0; t < 250; ++t) {  // 5 s at 50 Hz
      env.Step(a.data());
      ASSERT_FALSE(env.terminated()[0]) << name << " fell at step " << t;
    }
    const auto& s = env.env(0).robot_state();
    EXPECT_NEAR(s.root_pos[2], robot->spec().standing_root_height_m(), 0.03) << name;
    const Vec3 g = ProjectedGravity(QuatFromWxyz(s.root_quat.data()));
    EXPECT_LT((g - Vec3(0, 0, -1)).norm(), 0.05) << name;
  }
}

TEST(VectorEnv, TimeOutsAndTerminationsAreKeptApart) {
  auto robot = LoadRobot("g1");
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 1.0)));  // 51 frames
  VectorEnv env(QuietConfig(*robot), robot, motions);
  env.Reset();
  env.env(0).Reset(0, 0, {});
  const std::vector<float> a = ActionsFor(*robot, robot->init_pos().data());
  int steps = 0;
  while (!env.truncated()[0] && !env.terminated()[0] && steps < 100) {
    env.Step(a.data());
    ++steps;
  }
  // The clip ends at frame 50: a time-out (bootstrap), not a termination.
  EXPECT_EQ(steps, 50);
  EXPECT_EQ(env.truncated()[0], 1);
  EXPECT_EQ(env.terminated()[0], 0);
  EXPECT_EQ(env.finished_cause()[0], static_cast<uint8_t>(TerminationCause::kNone));
  EXPECT_GT(env.rewards()[0], 0.0f);
  // Now lift the robot 0.5 m above the reference: a termination.
  env.env(0).Reset(0, 0, {});
  mjData* d = env.env(0).data();
  d->qpos[robot->root_qpos_adr() + 2] += 0.5;
  mj_forward(env.env(0).model(), d);
  env.Step(a.data());
  EXPECT_EQ(env.terminated()[0], 1);
  EXPECT_EQ(env.truncated()[0], 0);
  // Why: the root's height error (kept past the in-place reset).
  EXPECT_EQ(env.finished_cause()[0], static_cast<uint8_t>(TerminationCause::kRootHeight));
  EXPECT_STREQ(TerminationCauseName(TerminationCause::kRootHeight), "root_height");
  EXPECT_EQ(env.reward_terms()[kSurvival], 0.0f);
  // The final critic observation shows the lifted state (root height), not
  // the new episode's.
  const int h = env.layouts().critic.Get("critic/root_height").offset;
  EXPECT_GT(env.final_critic_obs()[h], env.critic_obs()[h] + 0.3f);
  // The env was reset in place: the next observation is a new episode's.
  EXPECT_EQ(env.env(0).episode_step(), 0);
}

// termination.root_xy_error_m: a robot moved 0.4 m sideways of its
// reference terminates at 0.3 m and not at 0.5 m; 0 (the default) is off.
TEST(VectorEnv, AHorizontalRootErrorTerminatesOnlyPastItsThreshold) {
  auto robot = LoadRobot("g1");
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 4.0)));
  const std::vector<float> a = ActionsFor(*robot, robot->init_pos().data());
  for (double threshold : {0.0, 0.3, 0.5}) {
    auto c = QuietConfig(*robot);
    c.mutable_termination()->set_root_xy_error_m(threshold);
    VectorEnv env(c, robot, motions);
    env.Reset();
    env.env(0).Reset(0, 0, {});
    mjData* d = env.env(0).data();
    d->qpos[robot->root_qpos_adr() + 0] += 0.4;
    mj_forward(env.env(0).model(), d);
    env.Step(a.data());
    EXPECT_EQ(env.terminated()[0], threshold == 0.3 ? 1 : 0) << "threshold " << threshold;
    if (threshold == 0.3) {
      EXPECT_EQ(env.finished_cause()[0], static_cast<uint8_t>(TerminationCause::kRootXy));
    }
  }
}

// action.offset RAW_REFERENCE: q* = q_ref_raw(t) + scale * a, so a zero
// action holds the raw reference's joints; DEFAULT_POSE's zero is the
// default pose. The raw stream differs from the clean one here, and the
// target follows the raw one. scale_multiplier scales the residual.
TEST(VectorEnv, ResidualActionsTargetTheRawReferencesJoints) {
  auto robot = LoadRobot("g1");
  auto clean = std::make_shared<Clip>(MakeSquatSwayClip(*robot, 4.0));
  auto raw = std::make_shared<Clip>(*clean);
  for (double& q : raw->joint_pos) q += 0.05;  // a raw stream off the clean one
  auto motions = std::make_shared<MotionSet>();
  motions->AddPair(clean, raw);
  auto c = QuietConfig(*robot);
  c.set_physics_dt(c.control_dt());  // one substep: the torque is the first target's
  c.mutable_pd()->set_implicit_damping(false);
  c.mutable_action()->set_offset(config::ActionConfig::RAW_REFERENCE);
  c.mutable_action()->set_scale_multiplier(0.5);
  VectorEnv env(c, robot, motions);
  env.Reset();
  const int start = 60;
  for (float action : {0.0f, 0.4f}) {
    env.env(0).Reset(0, start, {});
    const mjData* d = env.env(0).data();
    std::vector<double> q(29), qd(29);
    for (int j = 0; j < 29; ++j) {
      q[j] = d->qpos[robot->joint_qpos_adr()[j]];
      qd[j] = d->qvel[robot->joint_dof_adr()[j]];
    }
    std::vector<float> a(29, action);
    // The env's own Step (VectorEnv would reset a terminated env, and with
    // it the torques).
    float reward = 0, terms[kNumRewardTerms];
    uint8_t terminated = 0, truncated = 0;
    EnvOutputs out;
    out.reward = &reward;
    out.reward_terms = terms;
    out.terminated = &terminated;
    out.truncated = &truncated;
    env.env(0).Step(a.data(), out);
    const FrameView r = ClipFrame(*raw, start);
    const double kp_scale = robot->spec().standby_kp_scale(), kd_scale = robot->spec().standby_kd_scale();
    for (int j = 0; j < 29; ++j) {
      const double target = r.joint_pos[j] + 0.5 * robot->action_scale()[j] * action;
      const double expected = PdTorque(target, q[j], qd[j], robot->kp()[j] * kp_scale, robot->kd()[j] * kd_scale,
                                       robot->torque_limit()[j]);
      EXPECT_NEAR(env.env(0).last_torque()[j], expected, 1e-9) << robot->joint_names()[j] << " a=" << action;
    }
  }
}

// disturbance_curriculum: before its start an episode is drawn with the
// nominal model (friction, gains, delay), no observation noise and no push;
// at full progress the same config randomizes.
TEST(VectorEnv, TheDisturbanceCurriculumHoldsDisturbancesOffUntilItsStart) {
  auto robot = LoadRobot("g1");
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 4.0)));
  auto c = BusyConfig(*robot, 1);
  c.set_num_envs(1);
  c.mutable_payload()->set_enabled(false);
  c.mutable_pd()->set_gain_set(config::PdConfig::STANDBY);  // holds the pose (BusyConfig's robots fall)
  c.mutable_disturbance_curriculum()->set_start_progress(0.3);
  c.mutable_disturbance_curriculum()->set_full_progress(0.6);
  const std::vector<float> a = ActionsFor(*robot, robot->init_pos().data());
  struct Seen {
    bool nominal_model = true;
    double max_obs_error = 0;  // measured joint positions vs the true ones
    double max_root_speed = 0;
  };
  auto run = [&](double progress) {
    VectorEnv env(c, robot, motions);
    env.SetProgress(progress);
    Seen seen;
    const int jp = env.layouts().teacher.Get("joint_pos_history").offset;
    for (int episode = 0; episode < 4; ++episode) {
      env.ResetEnv(0, 0, 0);
      const RandomizationState& dr = env.env(0).randomization();
      seen.nominal_model &= dr.friction_scale == 1.0 && dr.action_delay_substeps == 0 && dr.kp_scale[3] == 1.0 &&
                            dr.com_offset[0] == 0.0;
      for (int t = 0; t < 40; ++t) {
        env.Step(a.data());
        if (env.terminated()[0] || env.truncated()[0]) break;
        const auto& state = env.env(0).robot_state();
        for (int j = 0; j < 29; ++j) {
          seen.max_obs_error = std::max(seen.max_obs_error, std::abs(env.teacher_obs()[jp + j] - state.joint_pos[j]));
        }
        seen.max_root_speed = std::max(seen.max_root_speed, std::hypot(state.root_lin_vel[0], state.root_lin_vel[1]));
      }
    }
    return seen;
  };
  const Seen off = run(0.2);
  EXPECT_TRUE(off.nominal_model);
  EXPECT_LT(off.max_obs_error, 1e-5);
  const Seen on = run(1.0);
  EXPECT_FALSE(on.nominal_model);
  EXPECT_GT(on.max_obs_error, 1e-3);
  // Pushes (every 0.1-0.3 s, up to 0.5 m/s) move the root; without them the
  // standing robot barely moves.
  EXPECT_LT(off.max_root_speed, 0.1);
  EXPECT_GT(on.max_root_speed, 0.1);
}

// A teacher-only history (teacher_proprio_history_steps [0],
// teacher_previous_actions 1): the teacher's proprio blocks are the
// student's newest frame and newest action, value for value.
TEST(VectorEnv, ATeacherOnlyHistoryIsTheStudentsNewestFrameAndAction) {
  auto robot = LoadRobot("g1");
  auto c = QuietConfig(*robot);
  c.mutable_observation()->add_teacher_proprio_history_steps(0);
  c.mutable_observation()->set_teacher_previous_actions(1);
  VectorEnv env(c, robot, testing::StandAndSway(*robot));
  env.Reset();
  const auto& ls = env.layouts().student;
  const auto& lt = env.layouts().teacher;
  ASSERT_EQ(lt.Get("previous_actions").dim, 29);
  ASSERT_EQ(ls.Get("previous_actions").dim, 8 * 29);
  Rng rng(5, 0);
  std::vector<float> a(29);
  for (int t = 0; t < 12; ++t) {
    for (auto& x : a) x = static_cast<float>(rng.Uniform(-0.2, 0.2));
    env.Step(a.data());
    for (const char* block : {"gyro_history", "gravity_history", "joint_pos_history", "joint_vel_history",
                              "previous_actions"}) {
      const ObsBlock& bt = lt.Get(block);
      const ObsBlock& bs = ls.Get(block);
      for (int k = 0; k < bt.dim; ++k) {
        ASSERT_EQ(env.teacher_obs()[bt.offset + k], env.student_obs()[bs.offset + k]) << block << " " << k;
      }
    }
    for (int j = 0; j < 29; ++j) ASSERT_EQ(env.teacher_obs()[lt.Get("previous_actions").offset + j], a[j]);
  }
}

TEST(VectorEnv, WithoutAutoResetAFinishedEnvKeepsItsLastFrame) {
  auto robot = LoadRobot("g1");
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 1.0)));  // 51 frames
  VectorEnv env(QuietConfig(*robot), robot, motions);
  env.set_auto_reset(false);
  env.ResetEnv(0, 0, 0);
  const std::vector<float> a = ActionsFor(*robot, robot->init_pos().data());
  int steps = 0;
  while (!env.truncated()[0] && steps < 100) {
    env.Step(a.data());
    ++steps;
  }
  EXPECT_EQ(steps, 50);
  // Still on the clip's last frame, not a new episode's first.
  EXPECT_EQ(env.env(0).frame(), 50);
  EXPECT_EQ(env.env(0).episode_step(), 50);
}

TEST(ClipSampler, FailureWeightingFavorsClipsThatFail) {
  config::ResetConfig c;
  ClipSampler sampler(c, 3);
  EXPECT_NEAR(sampler.probability(0), 1.0 / 3, 1e-12);
  for (int i = 0; i < 20; ++i) {
    sampler.Record(2, true);
    sampler.Record(0, false);
  }
  sampler.Rebuild();
  EXPECT_GT(sampler.probability(2), 0.8);
  Rng rng(1, 0);
  int hits = 0;
  for (int i = 0; i < 1000; ++i) hits += sampler.Sample(rng) == 2;
  EXPECT_GT(hits, 800);
  c.set_clip_sampling(config::ResetConfig::UNIFORM);
  ClipSampler uniform(c, 3);
  uniform.Record(2, true);
  uniform.Rebuild();
  EXPECT_NEAR(uniform.probability(2), 1.0 / 3, 1e-12);
}

TEST(VectorEnv, MotionAtTheWrongFrameRateIsRejected) {
  auto robot = LoadRobot("g1");
  auto clip = std::make_shared<Clip>(MakeStandingClip(*robot, 1.0, 30.0));
  auto motions = std::make_shared<MotionSet>();
  motions->Add(clip);
  try {
    VectorEnv env(QuietConfig(*robot), robot, motions);
    FAIL() << "expected heft::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("fps 30"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace heft

#include "heft/sim/observation_layout.h"

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/motion/clip_kinematics.h"

#include "tests/sim/sim_test_util.h"

namespace heft {
namespace {

using testing::LoadRobot;
using testing::QuietConfig;

TEST(ObservationLayout, StudentMatchesTheDeployedL7LayoutOf1800) {
  const auto c = DefaultEnvConfig(testing::RobotSpec("l7"));
  const auto l = BuildObsLayouts(c, 29, 13);
  // n = 14 reference steps, H_p = 9, 8 previous actions, n_q = 29 (L7.md §6).
  EXPECT_EQ(l.student.Get("boot_indicator").dim, 1);
  EXPECT_EQ(l.student.Get("root_pos_command").dim, 13 * 3);    // (H_s - 1) x 3
  EXPECT_EQ(l.student.Get("root_rot_command").dim, 14 * 6);    // H_s x 6
  EXPECT_EQ(l.student.Get("target_joint_pos").dim, 14 * 29);   // H_s x n_q
  EXPECT_EQ(l.student.Get("target_joint_diff").dim, 14 * 29);  // H_s x n_q
  EXPECT_EQ(l.student.Get("target_root_height").dim, 14);      // H_s x 1
  EXPECT_EQ(l.student.Get("target_gravity").dim, 14 * 3);      // H_s x 3
  EXPECT_EQ(l.student.Get("gyro_history").dim, 9 * 3);         // H_p x 3
  EXPECT_EQ(l.student.Get("gravity_history").dim, 9 * 3);      // H_p x 3
  EXPECT_EQ(l.student.Get("joint_pos_history").dim, 9 * 29);   // H_p x n_q
  EXPECT_EQ(l.student.Get("joint_vel_history").dim, 9 * 29);   // H_p x n_q
  EXPECT_EQ(l.student.Get("previous_actions").dim, 8 * 29);    // 8 x n_q
  EXPECT_EQ(l.student.dim(), 1800);
  // Order = table order, boot first.
  EXPECT_EQ(l.student.blocks().front().name, "boot_indicator");
  EXPECT_EQ(l.student.Get("root_pos_command").offset, 1);
  EXPECT_EQ(l.student.Get("previous_actions").offset, 1800 - 232);
}

TEST(ObservationLayout, G1HeftTrackingStepsGive1729) {
  const auto c = LoadEnvConfig(SourcePath("configs/env/g1_tracking.textproto"));
  // G1.md §7: 13 steps -> 1 + 12*3 + 13*6 + 2*13*29 + 13 + 13*3 + 2*9*3 + 2*9*29 + 8*29 = 1729.
  EXPECT_EQ(BuildObsLayouts(c, 29, 13).student.dim(), 1729);
}

TEST(ObservationLayout, TeacherPrivilegedAndCriticDimensionsFollowTheConfig) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  auto* obs = c.mutable_observation();
  obs->clear_teacher_reference_steps();
  for (int s : {0, 2, 5, -3}) obs->add_teacher_reference_steps(s);  // H_t = 4
  obs->clear_proprio_history_steps();
  for (int s : {0, 4}) obs->add_proprio_history_steps(s);  // H_p = 2
  obs->set_previous_actions(3);
  obs->set_boot_indicator(false);
  const int nq = 29, nk = 13;
  const auto l = BuildObsLayouts(c, nq, nk);
  const int ref = 3 * 3 + 4 * 6 + 4 * nq * 2 + 4 + 4 * 3;  // 281
  const int prop = 2 * 3 * 2 + 2 * nq * 2 + 3 * nq;          // 12 + 116 + 87 = 215
  EXPECT_EQ(l.teacher.dim(), ref + prop);
  // Privileged: clean window + root pos/rot error + keypoint error + root
  // lin vel + contacts + payload force/load + randomization.
  const int priv = ref + 3 + 6 + nk * 3 + 3 + 2 + 6 + 2 + (7 + 2 * nq);
  EXPECT_EQ(l.privileged.dim(), priv);
  EXPECT_EQ(l.critic.dim(), l.teacher.dim() + priv + 1 + nk + nk * 3);
  EXPECT_FALSE(l.student.Has("boot_indicator"));
  EXPECT_TRUE(l.critic.Has("priv/payload_force"));
}

TEST(ObservationLayout, EncoderHiddenBlocksNameTheirPrivilegedColumnsAndLeaveTheCriticWhole) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  const auto full = BuildObsLayouts(c, 29, 13);
  EXPECT_TRUE(full.encoder_hidden.empty());
  c.mutable_observation()->add_encoder_hidden_blocks("root_pos_error");
  c.mutable_observation()->add_encoder_hidden_blocks("root_lin_vel");
  const auto l = BuildObsLayouts(c, 29, 13);
  const int pos = l.privileged.Get("root_pos_error").offset, vel = l.privileged.Get("root_lin_vel").offset;
  EXPECT_EQ(EncoderHiddenColumns(l), (std::vector<int>{pos, pos + 1, pos + 2, vel, vel + 1, vel + 2}));
  // The inputs are all still there: the encoder sees zeros, the critic the values.
  EXPECT_TRUE(l.privileged == full.privileged);
  EXPECT_TRUE(l.critic == full.critic);
  EXPECT_TRUE(l.critic.Has("priv/root_pos_error"));
}

TEST(ObservationLayout, AnEncoderHiddenBlockThatIsNotPrivilegedOrListedTwiceIsRefusedByName) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  c.mutable_observation()->add_encoder_hidden_blocks("gyro_history");  // an actor block
  try {
    BuildObsLayouts(c, 29, 13);
    FAIL() << "an actor block was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("observation.encoder_hidden_blocks: 'gyro_history': not a privileged block"),
              std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("root_pos_error"), std::string::npos) << e.what();
  }
  c.mutable_observation()->clear_encoder_hidden_blocks();
  c.mutable_observation()->add_encoder_hidden_blocks("root_pos_error");
  c.mutable_observation()->add_encoder_hidden_blocks("root_pos_error");
  try {
    BuildObsLayouts(c, 29, 13);
    FAIL() << "a block listed twice was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'root_pos_error' is listed twice"), std::string::npos) << e.what();
  }
}

TEST(Observations, StandingAtTheReferenceGivesIdentityCommandsAndZeroDifferences) {
  auto robot = LoadRobot("g1");
  VectorEnv env(QuietConfig(*robot), robot, testing::StandAndSway(*robot));
  const auto& l = env.layouts().student;
  TrackingEnv& e = env.env(0);
  std::vector<float> obs(l.dim());
  EnvOutputs out;
  out.student_obs = obs.data();
  e.Reset(0, 10, out);
  const float* rot = obs.data() + l.Get("root_rot_command").offset;
  for (int i = 0; i < 14; ++i) {
    EXPECT_NEAR(rot[6 * i + 0], 1.0f, 1e-6);
    EXPECT_NEAR(rot[6 * i + 1], 0.0f, 1e-6);
    EXPECT_NEAR(rot[6 * i + 4], 1.0f, 1e-6);
  }
  const float* pos = obs.data() + l.Get("root_pos_command").offset;
  for (int i = 0; i < 13 * 3; ++i) EXPECT_NEAR(pos[i], 0.0f, 1e-9);
  const float* diff = obs.data() + l.Get("target_joint_diff").offset;
  for (int i = 0; i < 14 * 29; ++i) EXPECT_NEAR(diff[i], 0.0f, 1e-9);
  const float* height = obs.data() + l.Get("target_root_height").offset;
  EXPECT_NEAR(height[0], 0.77202f, 1e-6);
  const float* grav = obs.data() + l.Get("gravity_history").offset;
  EXPECT_NEAR(grav[2], -1.0f, 1e-6);
  EXPECT_EQ(obs[l.Get("boot_indicator").offset], 1.0f);
}

TEST(Observations, BootIndicatorClearsOnceTheHistoryHoldsRealFrames) {
  auto robot = LoadRobot("g1");
  VectorEnv env(QuietConfig(*robot), robot, testing::StandAndSway(*robot));
  env.Reset();
  env.env(0).Reset(0, 0, {});
  const auto& l = env.layouts().student;
  const std::vector<float> a = testing::ActionsFor(*robot, robot->init_pos().data());
  for (int t = 1; t <= 21; ++t) {
    env.Step(a.data());
    const float boot = env.student_obs()[l.Get("boot_indicator").offset];
    EXPECT_EQ(boot, t < 20 ? 1.0f : 0.0f) << "step " << t;
  }
}

TEST(Observations, PreviousActionsAndHistoriesAreNewestFirstAtTheConfiguredOffsets) {
  auto robot = LoadRobot("g1");
  VectorEnv env(QuietConfig(*robot), robot, testing::StandAndSway(*robot));
  env.Reset();
  env.env(0).Reset(1, 0, {});
  const auto& l = env.layouts().student;
  const std::vector<int> hist = {0, 1, 2, 3, 4, 8, 12, 16, 20};
  std::vector<std::vector<float>> actions;
  std::vector<std::vector<double>> joint_pos;  // measured q after each step
  std::vector<float> a = testing::ActionsFor(*robot, robot->init_pos().data());
  for (int t = 0; t < 30; ++t) {
    a[5] = 0.01f * static_cast<float>(t);  // a distinct action per step
    env.Step(a.data());
    actions.push_back(a);
    joint_pos.push_back(env.env(0).robot_state().joint_pos);
  }
  const int t = 29;
  const float* prev = env.student_obs() + l.Get("previous_actions").offset;
  for (int k = 0; k < 8; ++k) EXPECT_FLOAT_EQ(prev[k * 29 + 5], actions[t - k][5]) << "slot " << k;
  const float* jp = env.student_obs() + l.Get("joint_pos_history").offset;
  for (size_t i = 0; i < hist.size(); ++i) {
    for (int j = 0; j < 29; ++j) {
      EXPECT_FLOAT_EQ(jp[i * 29 + j], static_cast<float>(joint_pos[t - hist[i]][j])) << "history " << hist[i];
    }
  }
}

TEST(Observations, ActorSeesTheRawStreamWhileRewardsAndPrivilegedSeeClean) {
  auto robot = LoadRobot("g1");
  auto clean = std::make_shared<Clip>(MakeStandingClip(*robot, 4.0));
  auto raw = std::make_shared<Clip>(*clean);
  raw->name = "standing_raw";
  // A VR-like artifact: the raw root floats 0.3 m higher, more than the
  // 0.25 m root-height termination threshold.
  for (int f = 0; f < raw->num_frames; ++f) raw->root_pos[3 * f + 2] += 0.3;
  auto motions = std::make_shared<MotionSet>();
  motions->AddPair(clean, raw);
  VectorEnv env(QuietConfig(*robot), robot, motions);
  env.Reset();
  env.env(0).Reset(0, 0, {});
  std::vector<float> a = testing::ActionsFor(*robot, robot->init_pos().data());
  for (int t = 0; t < 10; ++t) {
    env.Step(a.data());
    // Terminations read the clean stream: the robot standing on it is fine.
    ASSERT_EQ(env.terminated()[0], 0) << "step " << t;
  }
  const auto& ls = env.layouts().student;
  const auto& lp = env.layouts().privileged;
  EXPECT_NEAR(env.student_obs()[ls.Get("target_root_height").offset], 0.77202 + 0.3, 1e-6);
  EXPECT_NEAR(env.privileged_obs()[lp.Get("clean_target_root_height").offset], 0.77202, 1e-6);
  EXPECT_NEAR(env.teacher_obs()[env.layouts().teacher.Get("target_root_height").offset], 0.77202 + 0.3, 1e-6);
  // Rewards track the clean stream: the root position term stays near its
  // weight instead of 0.5 * exp(-0.3 / 0.3) = 0.18 against the raw stream.
  EXPECT_GT(env.reward_terms()[kRootPosition], 0.45f);
}

TEST(ObservationLayout, RootDisplacementErrorIsAbsentByDefaultAndAPrivilegedBlockWithSteps) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  const auto paper = BuildObsLayouts(c, 29, 13);
  EXPECT_FALSE(paper.privileged.Has("root_displacement_error"));
  c.mutable_observation()->set_displacement_error_steps(20);
  const auto l = BuildObsLayouts(c, 29, 13);
  EXPECT_EQ(l.privileged.Get("root_displacement_error").dim, 3);
  EXPECT_EQ(l.privileged.dim(), paper.privileged.dim() + 3);
  EXPECT_TRUE(l.critic.Has("priv/root_displacement_error"));
  EXPECT_EQ(l.student.dim(), paper.student.dim());  // never the deployed layout
  c.mutable_observation()->set_displacement_error_steps(-1);
  try {
    ValidateEnvConfig(c, "env.textproto");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("env.textproto"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("observation.displacement_error_steps"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("-1"), std::string::npos) << e.what();
  }
  c.mutable_observation()->set_displacement_error_steps(501);
  EXPECT_THROW(ValidateEnvConfig(c, "env.textproto"), Error);
  c.mutable_observation()->set_displacement_error_steps(500);
  EXPECT_NO_THROW(ValidateEnvConfig(c, "env.textproto"));
}

TEST(Observations, RootDisplacementErrorIsTheRootErrorsChangeOverTheLastNStepsInTheRobotFrame) {
  auto robot = LoadRobot("g1");
  // The clean reference, turned 90 degrees (facing world +y), walks away
  // along world y at 0.5 m/s while the robot holds its pose: the root error
  // grows every step, along the robot's own x.
  auto clip = std::make_shared<Clip>(MakeStandingClip(*robot, 4.0));
  const Quat yaw(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitZ()));
  for (int f = 0; f < clip->num_frames; ++f) {
    clip->root_pos[3 * f + 1] += 0.5 * f / clip->fps;
    QuatToWxyz(yaw * QuatFromWxyz(&clip->root_quat[4 * f]), &clip->root_quat[4 * f]);
  }
  ComputeClipKinematics(*robot, clip.get());
  auto motions = std::make_shared<MotionSet>();
  motions->Add(clip);
  auto c = QuietConfig(*robot);
  constexpr int kN = 5;
  c.mutable_observation()->set_displacement_error_steps(kN);
  VectorEnv env(c, robot, motions);
  env.Reset();
  const auto& lp = env.layouts().privileged;
  const int pos = lp.Get("root_pos_error").offset, disp = lp.Get("root_displacement_error").offset;
  std::vector<float> first(lp.dim());
  EnvOutputs out;
  out.privileged_obs = first.data();
  env.env(0).Reset(0, 0, out);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(first[disp + k], 0.0f, 1e-6);  // no change yet
  // Per step, the world-frame error from the root_pos_error block and the robot's orientation.
  const Quat q0 = QuatFromWxyz(env.env(0).robot_state().root_quat.data());
  std::vector<Vec3> world_error = {q0 * Vec3(first[pos], first[pos + 1], first[pos + 2])};
  const std::vector<float> a = testing::ActionsFor(*robot, robot->init_pos().data());
  for (int t = 1; t <= 12; ++t) {
    env.Step(a.data());
    ASSERT_EQ(env.terminated()[0], 0) << "step " << t;
    const float* o = env.privileged_obs();
    const Quat q = QuatFromWxyz(env.env(0).robot_state().root_quat.data());
    world_error.push_back(q * Vec3(o[pos], o[pos + 1], o[pos + 2]));
    const Vec3 expected = q.conjugate() * (world_error[t] - world_error[std::max(0, t - kN)]);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(o[disp + k], expected[k], 2e-4) << "step " << t << " axis " << k;
  }
  // Once the window is full, the change covers the last N steps only (less
  // than the whole error; the robot, reset at the reference's velocity,
  // slows down while the reference goes on) and lies along the robot's x,
  // world y (in the world frame it would lie along y).
  const float* o = env.privileged_obs();
  EXPECT_GT(o[disp], 0.005f);
  EXPECT_LT(std::abs(o[disp + 1]), 0.2f * o[disp]);
  EXPECT_GT(o[pos], o[disp] + 0.005f);
}

}  // namespace
}  // namespace heft

#include "heft/sim/rewards.h"

#include <cmath>

#include <gtest/gtest.h>

#include "heft/common/math.h"
#include "heft/robot/robot_state.h"
#include "tests/sim/sim_test_util.h"

namespace heft {
namespace {

// The robot's measured state set exactly to a clip frame, read back through
// the simulator's own path.
struct TrackedState {
  RobotStateBuffer buffer;
  uint8_t contact[2] = {1, 1};
  std::vector<double> zeros, limits;
  FrameView View() const {
    FrameView v;
    v.root_pos = buffer.root_pos.data();
    v.root_quat = buffer.root_quat.data();
    v.root_lin_vel = buffer.root_lin_vel.data();
    v.root_ang_vel = buffer.root_ang_vel.data();
    v.joint_pos = buffer.joint_pos.data();
    v.joint_vel = buffer.joint_vel.data();
    v.body_pos = buffer.body_pos.data();
    v.body_quat = buffer.body_quat.data();
    v.body_lin_vel = buffer.body_lin_vel.data();
    v.body_ang_vel = buffer.body_ang_vel.data();
    v.foot_contact = contact;
    return v;
  }
};

void SetToFrame(const RobotModel& robot, const FrameView& f, TrackedState* s) {
  mjData* d = mj_makeData(robot.model());
  WriteRobotQpos(robot, f.root_pos, f.root_quat, f.joint_pos, d);
  WriteRobotQvel(robot, f.root_quat, f.root_lin_vel, f.root_ang_vel, f.joint_vel, d);
  ComputeKinematics(robot.model(), d);
  s->buffer.Allocate(robot.num_joints(), robot.num_keypoints());
  ReadRobotState(robot, robot.model(), d, &s->buffer);
  mj_deleteData(d);
  s->contact[0] = f.foot_contact[0];
  s->contact[1] = f.foot_contact[1];
  s->zeros.assign(robot.num_joints(), 0.0);
}

RewardInputs Inputs(const RobotModel& robot, const TrackedState& s, const FrameView& ref) {
  RewardInputs in;
  in.robot = s.View();
  in.reference = ref;
  in.num_joints = robot.num_joints();
  in.num_keypoints = robot.num_keypoints();
  in.action = s.zeros.data();
  in.previous_action = s.zeros.data();
  in.torque = s.zeros.data();
  in.torque_limit = robot.torque_limit().data();
  in.joint_lower = robot.joint_lower().data();
  in.joint_upper = robot.joint_upper().data();
  in.foot_keypoint[0] = robot.foot_keypoints()[0];
  in.foot_keypoint[1] = robot.foot_keypoints()[1];
  return in;
}

RewardParams PaperParams() { return RewardParams::FromConfig(DefaultEnvConfig(testing::RobotSpec("g1")).reward()); }

TEST(Rewards, APerfectlyTrackedStepGivesEachTrackingTermExactlyItsWeight) {
  const RewardParams p = PaperParams();
  for (const char* name : {"g1", "l7"}) {
    auto robot = testing::LoadRobot(name);
    const Clip clip = MakeSquatSwayClip(*robot, 4.0);
    for (int frame : {0, 37, 120, 199}) {
      const FrameView ref = ClipFrame(clip, frame);
      TrackedState s;
      SetToFrame(*robot, ref, &s);
      double terms[kNumRewardTerms];
      ComputeRewards(p, Inputs(*robot, s, ref), terms);
      for (int k = 0; k < kNumTrackingTerms; ++k) {
        EXPECT_EQ(terms[k], p.weight[k]) << name << " frame " << frame << " " << RewardTermNames()[k];
      }
      EXPECT_EQ(terms[kSurvival], 3.0);
      EXPECT_EQ(terms[kJointPositionLimit], 0.0);
      EXPECT_EQ(terms[kJointTorqueLimit], 0.0);
      EXPECT_EQ(terms[kDenseFootContact], 0.0);
    }
  }
}

TEST(Rewards, TermsMatchHandComputedValues) {
  const RewardParams p = PaperParams();
  auto robot = testing::LoadRobot("g1");
  const Clip clip = MakeStandingClip(*robot, 1.0);
  const FrameView ref = ClipFrame(clip, 0);
  TrackedState s;
  SetToFrame(*robot, ref, &s);
  // Root shifted 0.3 m along x: e_root_pos = 0.3; body-frame keypoints are
  // unchanged by a pure translation.
  s.buffer.root_pos[0] += 0.3;
  for (int k = 0; k < robot->num_keypoints(); ++k) s.buffer.body_pos[3 * k] += 0.3;
  // Joint 3 off by 0.5 rad and moving at 2 rad/s.
  s.buffer.joint_pos[3] += 0.5;
  s.buffer.joint_vel[3] = 2.0;
  std::vector<double> action(29, 0.0), prev(29, 0.0), torque(29, 0.0);
  action[0] = 1.0;
  action[1] = -1.0;
  torque[0] = 0.9 * robot->torque_limit()[0];
  RewardInputs in = Inputs(*robot, s, ref);
  in.action = action.data();
  in.previous_action = prev.data();
  in.torque = torque.data();
  double terms[kNumRewardTerms];
  ComputeRewards(p, in, terms);
  EXPECT_NEAR(terms[kRootPosition], 0.5 * std::exp(-0.3 / 0.3), 1e-12);
  EXPECT_NEAR(terms[kKeypointPosition], 2.0, 1e-12);
  EXPECT_NEAR(terms[kJointPosition], 1.0 * std::exp(-(0.5 / 29) / 0.5), 1e-12);
  EXPECT_NEAR(terms[kJointVelocity], 0.5 * std::exp(-(2.0 / 29) / 3.0), 1e-12);
  // -w sum qd^2 = -5e-4 * 4
  EXPECT_NEAR(terms[kJointVelocityRegularizer], -5e-4 * 4.0, 1e-15);
  // -w ||a_t - a_{t-1}||^2 = -0.02 * 2
  EXPECT_NEAR(terms[kActionRateRegularizer], -0.02 * 2.0, 1e-15);
  // -w (0.9 - 0.75) = -0.01 * 0.15
  EXPECT_NEAR(terms[kJointTorqueLimit], -0.01 * 0.15, 1e-12);
}

TEST(Rewards, AYawedRootCostsRootRotationOnlyBecauseKeypointTermsAreBodyFrame) {
  const RewardParams p = PaperParams();
  auto robot = testing::LoadRobot("g1");
  const Clip clip = MakeStandingClip(*robot, 1.0);
  const FrameView ref = ClipFrame(clip, 0);
  TrackedState s;
  SetToFrame(*robot, ref, &s);
  // Rotate the whole standing robot by 0.3 rad about the vertical through
  // its root: root rotation error 0.3; body-frame keypoints unchanged.
  const Quat yaw = YawQuat(0.3);
  const Vec3 p0 = Vec3From(s.buffer.root_pos.data());
  QuatToWxyz(yaw * QuatFromWxyz(s.buffer.root_quat.data()), s.buffer.root_quat.data());
  for (int k = 0; k < robot->num_keypoints(); ++k) {
    const Vec3 x = p0 + yaw * (Vec3From(&s.buffer.body_pos[3 * k]) - p0);
    for (int i = 0; i < 3; ++i) s.buffer.body_pos[3 * k + i] = x[i];
    QuatToWxyz(yaw * QuatFromWxyz(&s.buffer.body_quat[4 * k]), &s.buffer.body_quat[4 * k]);
  }
  double terms[kNumRewardTerms];
  ComputeRewards(p, Inputs(*robot, s, ref), terms);
  EXPECT_NEAR(terms[kRootRotation], 0.5 * std::exp(-0.3 / 0.4), 1e-12);
  EXPECT_NEAR(terms[kRootPosition], 0.5, 1e-12);
  EXPECT_NEAR(terms[kKeypointPosition], 2.0, 1e-12);
  EXPECT_NEAR(terms[kKeypointRotation], 2.0, 1e-12);
  // A body-frame root velocity error: the robot moves 0.5 m/s forward in its
  // own frame while the reference stands: e = 0.5.
  const Vec3 v = QuatFromWxyz(s.buffer.root_quat.data()) * Vec3(0.5, 0, 0);
  for (int i = 0; i < 3; ++i) s.buffer.root_lin_vel[i] = v[i];
  ComputeRewards(p, Inputs(*robot, s, ref), terms);
  EXPECT_NEAR(terms[kRootLinearVelocity], 1.0 * std::exp(-0.5 / 1.0), 1e-12);
}

TEST(Rewards, JointBeyondTheSoftLimitIsPenalizedByItsNormalizedViolation) {
  const RewardParams p = PaperParams();
  auto robot = testing::LoadRobot("g1");
  const Clip clip = MakeStandingClip(*robot, 1.0);
  const FrameView ref = ClipFrame(clip, 0);
  TrackedState s;
  SetToFrame(*robot, ref, &s);
  const double lo = robot->joint_lower()[3], hi = robot->joint_upper()[3];
  // Soft upper limit = mid + 0.45 * range; put the knee 0.01 * range beyond it.
  s.buffer.joint_pos[3] = 0.5 * (lo + hi) + 0.46 * (hi - lo);
  double terms[kNumRewardTerms];
  ComputeRewards(p, Inputs(*robot, s, ref), terms);
  EXPECT_NEAR(terms[kJointPositionLimit], -0.01, 1e-9);
}

TEST(Rewards, FootTermsRewardMatchedTouchdownsAndPenalizeMismatches) {
  const RewardParams p = PaperParams();
  auto robot = testing::LoadRobot("g1");
  const Clip clip = MakeStandingClip(*robot, 1.0);
  const FrameView ref = ClipFrame(clip, 0);  // both reference feet in contact
  ASSERT_EQ(ref.foot_contact[0], 1);
  TrackedState s;
  SetToFrame(*robot, ref, &s);
  s.contact[1] = 0;  // right foot in the air: a mismatch
  RewardInputs in = Inputs(*robot, s, ref);
  in.touchdown[0] = true;  // left foot just landed after 0.3 s of air time
  in.air_time_s[0] = 0.3;
  double terms[kNumRewardTerms];
  ComputeRewards(p, in, terms);
  EXPECT_NEAR(terms[kReferenceFootAirTime], 5.0 * 0.3, 1e-12);
  // Left matched at zero height error (0), right mismatched (-1); mean -0.5.
  EXPECT_NEAR(terms[kDenseFootContact], -0.5, 1e-12);
  // A touchdown longer than max_air_time_s is capped.
  in.air_time_s[0] = 2.0;
  ComputeRewards(p, in, terms);
  EXPECT_NEAR(terms[kReferenceFootAirTime], 5.0 * 0.5, 1e-12);
}

TEST(Rewards, SurvivalIsZeroOnATerminatedStep) {
  const RewardParams p = PaperParams();
  auto robot = testing::LoadRobot("g1");
  const Clip clip = MakeStandingClip(*robot, 1.0);
  TrackedState s;
  SetToFrame(*robot, ClipFrame(clip, 0), &s);
  RewardInputs in = Inputs(*robot, s, ClipFrame(clip, 0));
  in.terminated = true;
  double terms[kNumRewardTerms];
  ComputeRewards(p, in, terms);
  EXPECT_EQ(terms[kSurvival], 0.0);
}

}  // namespace
}  // namespace heft

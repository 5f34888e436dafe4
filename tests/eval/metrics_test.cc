// Appendix "Evaluation Protocol" metrics on synthetic rollouts with
// hand-computed values.
#include "heft/eval/metrics.h"

#include <cmath>

#include <gtest/gtest.h>

#include "heft/common/error.h"

namespace heft {
namespace {

constexpr double kYaw90[4] = {0.70710678118654752, 0.0, 0.0, 0.70710678118654752};
constexpr double kIdentity[4] = {1.0, 0.0, 0.0, 0.0};

struct Frame {
  double p[3], q[4], v[3], w[3], k[6];           // robot (2 keypoints)
  double rp[3], rq[4], rv[3], rw[3], rk[6];      // reference
};

RolloutTrace Make(const std::string& name, int horizon, bool completed, const std::vector<Frame>& frames) {
  RolloutTrace r;
  r.motion = name;
  r.horizon = horizon;
  r.completed = completed;
  r.num_keypoints = 2;
  for (const Frame& f : frames) r.AddFrame(f.p, f.q, f.v, f.w, f.k, f.rp, f.rq, f.rv, f.rw, f.rk);
  return r;
}

// Completed, horizon 2. Frame 0 carries large errors that must not count.
// t=1: keypoint errors 0.3 and 0.1; the robot is yawed 90 deg and moves
//      along world +y at 1 m/s, which is body +x: no velocity error against
//      a reference moving along +x unrotated (a world-frame error would be
//      sqrt 2); yaw rate 1 rad/s against 0: e_w 1.
// t=2: keypoint errors 0.4 and 0.1; v (1,0,0) against (0.4,0,0): e_v 0.6.
// Root: starts at (10,10), ends at (11,10.3): displacement (1,0.3) against
// the reference's (1.4,0): e_XY = |(-0.4, 0.3)| = 0.5.
RolloutTrace Completed() {
  std::vector<Frame> f(3);
  f[0] = {{10, 10, 0.8}, {1, 0, 0, 0}, {9, 9, 9}, {9, 9, 9}, {5, 0, 0, 0, 5, 0},
          {0, 0, 0.8}, {1, 0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {0, 0, 0, 0, 0, 0}};
  f[1] = {{10.5, 10, 0.8}, {kYaw90[0], 0, 0, kYaw90[3]}, {0, 1, 0}, {0, 0, 1}, {0.3, 0, 0, 1, 1, 1.1},
          {0.5, 0, 0.8}, {1, 0, 0, 0}, {1, 0, 0}, {0, 0, 0}, {0, 0, 0, 1, 1, 1}};
  f[2] = {{11, 10.3, 0.8}, {1, 0, 0, 0}, {1, 0, 0}, {0, 0, 0}, {0, 0.4, 0, 2, 2, 2.1},
          {1.4, 0, 0.8}, {1, 0, 0, 0}, {0.4, 0, 0}, {0, 0, 0}, {0, 0, 0, 2, 2, 2}};
  return Make("completed", 2, true, f);
}

// Terminated after one evaluated frame of a horizon of 4 (the terminating
// step's frame is never recorded). t=1: keypoint errors 0.2 and 0.1,
// v (0,0,0) against (0.2,0,0): e_v 0.2; w (0,0,0.5) against 0: e_w 0.5.
// Root (0.1,0) against (0.5,0): e_XY 0.4.
RolloutTrace Terminated() {
  std::vector<Frame> f(2);
  f[0] = {{0, 0, 0.8}, {1, 0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {0, 0, 0, 0, 0, 0},
          {0, 0, 0.8}, {1, 0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {0, 0, 0, 0, 0, 0}};
  f[1] = {{0.1, 0, 0.8}, {1, 0, 0, 0}, {0, 0, 0}, {0, 0, 0.5}, {0, 0, 0.2, 0, 0.1, 0},
          {0.5, 0, 0.8}, {1, 0, 0, 0}, {0.2, 0, 0}, {0, 0, 0}, {0, 0, 0, 0, 0, 0}};
  return Make("terminated", 4, false, f);
}

TEST(RolloutSums, SumsFramesOneToTAndSkipsTheResetFrame) {
  const RolloutSums s = SumRollout(Completed());
  EXPECT_EQ(s.frames, 2);
  EXPECT_NEAR(s.keypoint_error_sum, 0.3 + 0.1 + 0.4 + 0.1, 1e-12);
  EXPECT_NEAR(s.lin_vel_error_sum, 0.0 + 0.6, 1e-12);
  EXPECT_NEAR(s.ang_vel_error_sum, 1.0 + 0.0, 1e-12);
  EXPECT_NEAR(s.final_xy_error, 0.5, 1e-12);
}

TEST(RolloutSums, VelocitiesAreComparedInEachOnesBodyFrame) {
  // Both yawed 90 deg, both moving along world +y: no error. The robot
  // unrotated while the reference is yawed: body (0,1,0) vs (1,0,0).
  RolloutTrace r;
  r.num_keypoints = 0;
  const double p[3] = {0, 0, 0}, v[3] = {0, 1, 0}, zero[3] = {0, 0, 0};
  r.AddFrame(p, kIdentity, zero, zero, nullptr, p, kIdentity, zero, zero, nullptr);
  r.AddFrame(p, kYaw90, v, zero, nullptr, p, kYaw90, v, zero, nullptr);
  r.AddFrame(p, kIdentity, v, zero, nullptr, p, kYaw90, v, zero, nullptr);
  r.horizon = 2;
  r.completed = true;
  const RolloutSums s = SumRollout(r);
  EXPECT_NEAR(s.lin_vel_error_sum, 0.0 + std::sqrt(2.0), 1e-12);
}

TEST(ComputeMetrics, SuccessIsSegmentWeightedAndMeansAreFrameWeighted) {
  const EvalMetrics m = ComputeMetrics({Completed(), Terminated()});
  EXPECT_EQ(m.rollouts, 2);
  EXPECT_EQ(m.successes, 1);
  // One of two segments completes, whatever their lengths.
  EXPECT_DOUBLE_EQ(m.success, 0.5);
  // e_XY: one value per rollout, (0.5 + 0.4) / 2.
  EXPECT_NEAR(m.final_xy_error_m, 0.45, 1e-12);
  // sum_i T_i = 2 + 1 frames; the terminated rollout's frame counts.
  EXPECT_EQ(m.frames, 3);
  // MPJPE = (0.3 + 0.1 + 0.4 + 0.1 + 0.2 + 0.1) / (3 frames x 2 keypoints)
  // = 0.2 (a per-rollout mean of means would be (0.225 + 0.15) / 2).
  EXPECT_NEAR(m.mpjpe_m, 1.2 / 6.0, 1e-12);
  // e_v = (0 + 0.6 + 0.2) / 3, e_w = (1 + 0 + 0.5) / 3.
  EXPECT_NEAR(m.root_lin_vel_error_mps, 0.8 / 3.0, 1e-12);
  EXPECT_NEAR(m.root_ang_vel_error_radps, 0.5, 1e-12);
}

TEST(ComputeMetrics, ARolloutThatTerminatesOnItsFirstStepCountsOnlyForSuccess) {
  RolloutTrace first_step = Terminated();
  // Keep frame 0 only.
  for (auto* v : {&first_step.root_pos, &first_step.root_lin_vel, &first_step.root_ang_vel, &first_step.ref_root_pos,
                  &first_step.ref_root_lin_vel, &first_step.ref_root_ang_vel}) {
    v->resize(3);
  }
  first_step.root_quat.resize(4);
  first_step.ref_root_quat.resize(4);
  first_step.keypoint_pos.resize(6);
  first_step.ref_keypoint_pos.resize(6);
  EXPECT_EQ(first_step.evaluated_frames(), 0);
  EXPECT_DOUBLE_EQ(FinalRootErrorXy(first_step), 0.0);
  const EvalMetrics m = ComputeMetrics({Completed(), first_step});
  EXPECT_DOUBLE_EQ(m.success, 0.5);
  EXPECT_EQ(m.frames, 2);
  EXPECT_NEAR(m.mpjpe_m, 0.9 / 4.0, 1e-12);
  EXPECT_NEAR(m.final_xy_error_m, 0.25, 1e-12);
}

TEST(ComputeMetrics, AnEmptySetIsAllZerosWithTheJointAccelerationsNotMeasured) {
  const EvalMetrics m = ComputeMetrics({});
  EXPECT_EQ(m.rollouts, 0);
  EXPECT_EQ(m.success, 0.0);
  EXPECT_EQ(m.mpjpe_m, 0.0);
  EXPECT_EQ(m.joint_acc_radps2, -1.0);  // not measured
  EXPECT_EQ(m.ref_joint_acc_radps2, -1.0);
}

TEST(RolloutTrace, MalformedRolloutsAreRejectedWithTheArrayNamed) {
  RolloutTrace r = Completed();
  r.ref_root_quat.pop_back();
  EXPECT_THROW(
      {
        try {
          ComputeMetrics({r});
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("ref_root_quat"), std::string::npos) << e.what();
          throw;
        }
      },
      Error);
  RolloutTrace short_complete = Completed();
  short_complete.horizon = 5;  // "completed" but only 2 frames recorded
  EXPECT_THROW(SumRollout(short_complete), Error);
  EXPECT_THROW(SumRollout(RolloutTrace{}), Error);
}

TEST(RolloutTrace, PlaybackArraysAreOptionalButCoverEveryFrameWhenPresent) {
  RolloutTrace r = Completed();
  EXPECT_NO_THROW(r.Validate());  // none recorded
  r.num_joints = 2;
  const double q[2] = {0.1, 0.2}, f[6] = {0, 0, -9.81, 0, 0, -9.81};
  r.AddPlayback(q, f);
  try {
    r.Validate();
    ADD_FAILURE() << "one playback frame of " << r.evaluated_frames() + 1 << " was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("joint_pos"), std::string::npos) << e.what();
  }
  while (r.joint_pos.size() < 2u * (r.evaluated_frames() + 1)) r.AddPlayback(q, f);
  EXPECT_NO_THROW(r.Validate());
}

// Joint acceleration: joint 0 follows q = 0.5 a t^2 (|q''| = a = 3 rad/s^2
// at every interior frame), joint 1 alternates +-0.01 rad each 0.02 s step
// (chatter: |q''| = 4 * 0.01 / 0.02^2 = 100 rad/s^2); the reference holds
// still. Frames 1..T-1 only (both neighbours recorded); without a control
// period or joint positions the metric is not measured (-1).
TEST(Metrics, JointAccelerationIsTheMeanSecondDifferenceOverInteriorFrames) {
  RolloutTrace r = Completed();  // 3 frames: one interior frame (t = 1)
  r.num_joints = 2;
  r.control_dt_s = 0.02;
  const double f[6] = {0, 0, 0, 0, 0, 0}, still[2] = {0.5, 0.5};
  for (int t = 0; t < 3; ++t) {
    const double dt = 0.02 * t;
    const double q[2] = {0.5 * 3.0 * dt * dt, t % 2 == 0 ? 0.01 : -0.01};
    r.AddPlayback(q, f, still);
  }
  const RolloutSums s = SumRollout(r);
  EXPECT_EQ(s.joint_acc_terms, 2);
  EXPECT_NEAR(s.joint_acc_sum, 3.0 + 100.0, 1e-9);
  EXPECT_EQ(s.ref_joint_acc_sum, 0.0);
  EXPECT_EQ(s.ref_joint_acc_terms, 2);
  const EvalMetrics m = ComputeMetrics({r});
  EXPECT_NEAR(m.joint_acc_radps2, 51.5, 1e-9);
  EXPECT_EQ(m.ref_joint_acc_radps2, 0.0);

  // A rollout with one evaluated frame has no interior frame: it adds no
  // terms, and the mean is the other rollout's.
  RolloutTrace one = Terminated();
  one.num_joints = 2;
  one.control_dt_s = 0.02;
  for (int t = 0; t < 2; ++t) one.AddPlayback(still, f, still);
  EXPECT_NEAR(ComputeMetrics({r, one}).joint_acc_radps2, 51.5, 1e-9);

  // Frame weighting: a rollout with two interior frames, its joints still
  // (|q''| = 0), beside r's one interior frame: (103 + 0) / (2 + 4) terms.
  std::vector<Frame> still_frames(4);
  for (Frame& fr : still_frames) {
    fr = Frame{};
    fr.q[0] = 1;  // identity orientations
    fr.rq[0] = 1;
  }
  RolloutTrace longer = Make("longer", 3, true, still_frames);
  longer.num_joints = 2;
  longer.control_dt_s = 0.02;
  for (int t = 0; t < 4; ++t) longer.AddPlayback(still, f, still);
  EXPECT_EQ(SumRollout(longer).joint_acc_terms, 4);
  EXPECT_NEAR(ComputeMetrics({r, longer}).joint_acc_radps2, 103.0 / 6.0, 1e-9);

  RolloutTrace no_dt = r;
  no_dt.control_dt_s = 0;
  EXPECT_EQ(ComputeMetrics({no_dt}).joint_acc_radps2, -1.0);
  EXPECT_EQ(ComputeMetrics({Completed()}).joint_acc_radps2, -1.0);
  RolloutTrace bad_dt = r;
  bad_dt.control_dt_s = -0.02;
  EXPECT_THROW(SumRollout(bad_dt), Error);
  RolloutTrace short_ref = r;
  short_ref.ref_joint_pos.pop_back();
  try {
    SumRollout(short_ref);
    ADD_FAILURE() << "a short ref_joint_pos was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ref_joint_pos"), std::string::npos) << e.what();
  }
}

// Root-relative MPJPE: the robot is 2 m away and turned 90 degrees, its
// keypoints placed exactly as the reference's relative to its own root:
// world MPJPE is large, the root-relative one is 0. Then one keypoint is
// 0.3 m off in the robot's own frame: root-relative 0.3 / 2 per frame.
TEST(Metrics, RootRelativeMpjpeIgnoresWhereTheRootIsAndWhichWayItFaces) {
  std::vector<Frame> f(3);
  // Reference: root at the origin facing +x, keypoints at (1,0,0) and (0,1,0) from it.
  // Robot: root at (2,0,0) facing +y, so its "x" is world +y.
  for (int t = 0; t < 3; ++t) {
    f[t] = {{2, 0, 0}, {kYaw90[0], 0, 0, kYaw90[3]}, {0, 0, 0}, {0, 0, 0}, {2, 1, 0, 1, 0, 0},
            {0, 0, 0}, {1, 0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {1, 0, 0, 0, 1, 0}};
  }
  // t=2: the robot's first keypoint 0.3 m further along its own x (world +y).
  f[2].k[1] = 1.3;
  const EvalMetrics m = ComputeMetrics({Make("turned", 2, true, f)});
  // World: t=1 keypoints (2,1,0) vs (1,0,0) and (1,0,0) vs (0,1,0): sqrt2 each;
  // t=2: |(1,0.3,0)-(... )| = |(2,1.3,0)-(1,0,0)| = sqrt(1+1.69), and sqrt2.
  EXPECT_NEAR(m.mpjpe_m, (3 * std::sqrt(2.0) + std::sqrt(2.69)) / 4.0, 1e-9);
  EXPECT_NEAR(m.mpjpe_local_m, 0.3 / 4.0, 1e-9);
}

}  // namespace
}  // namespace heft

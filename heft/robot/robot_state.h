// Moving robot state between MuJoCo's mjData and heft's frame layout
// (root pose, joints, keypoint bodies; velocities in the world frame). The
// clip builder and the simulator use these same functions, so a robot set
// to a clip frame reads back bit-identical values.
#pragma once

#include <vector>

#include <mujoco/mujoco.h>

#include "heft/robot/robot_model.h"

namespace heft {

// Owned storage in FrameView layout for one robot state.
struct RobotStateBuffer {
  std::vector<double> root_pos, root_quat, root_lin_vel, root_ang_vel;
  std::vector<double> joint_pos, joint_vel;
  std::vector<double> body_pos, body_quat, body_lin_vel, body_ang_vel;
  // Body-frame root angular velocity (the IMU gyro) and linear velocity.
  std::vector<double> root_ang_vel_local, root_lin_vel_local;

  void Allocate(int num_joints, int num_bodies);
};

// Writes root pose/velocity and joint positions/velocities into d->qpos and
// d->qvel. Velocities are world-frame; the free joint's angular velocity is
// stored body-frame as MuJoCo expects. Other dofs are left untouched.
void WriteRobotQpos(const RobotModel& robot, const double* root_pos, const double* root_quat,
                    const double* joint_pos, mjData* d);
void WriteRobotQvel(const RobotModel& robot, const double* root_quat, const double* root_lin_vel,
                    const double* root_ang_vel_world, const double* joint_vel, mjData* d);

// Runs the position and velocity stages MuJoCo's step pipeline runs (the
// same functions as mj_step1 for positions/velocities: kinematics, COM
// positions, COM velocities) without collision or constraints.
void ComputeKinematics(const mjModel* m, mjData* d);

// Reads root, joint and keypoint-body state from d into out. Requires d's
// kinematics (xpos, xquat, subtree_com, cvel) to be current.
void ReadRobotState(const RobotModel& robot, const mjModel* m, const mjData* d,
                    RobotStateBuffer* out);

}  // namespace heft

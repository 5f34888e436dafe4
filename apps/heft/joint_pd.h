// The joint PD that `heft bench sim`'s bare loop and `heft bench solver`
// hold their robots with, applied as the env applies its PD
// (heft/sim/tracking_env.cc): with implicit damping, kd goes into MuJoCo's
// dof damping (stable at any kd) and the explicit kd * qd is added back
// through qfrc_applied, so the net torque is the clipped PD torque.
#pragma once

#include <vector>

#include <mujoco/mujoco.h>

#include "heft/robot/pd_controller.h"
#include "heft/robot/robot_model.h"

namespace heft::cli {

class JointPd {
 public:
  // The standby gains (RobotSpec's standby scales) when `standby`, else the
  // policy gains. With `implicit`, adds kd to `model`'s dof damping.
  JointPd(const RobotModel& robot, bool standby, bool implicit, mjModel* model) : robot_(robot), implicit_(implicit) {
    for (int j = 0; j < robot.num_joints(); ++j) {
      kp_.push_back(robot.kp()[j] * (standby ? robot.spec().standby_kp_scale() : 1.0));
      kd_.push_back(robot.kd()[j] * (standby ? robot.spec().standby_kd_scale() : 1.0));
      if (implicit_) model->dof_damping[robot.joint_dof_adr()[j]] += kd_[j];
    }
  }
  // ctrl (and qfrc_applied) for one physics step toward the joint `target`.
  void Apply(const double* target, mjData* d) const {
    for (int j = 0; j < robot_.num_joints(); ++j) {
      const double qd = d->qvel[robot_.joint_dof_adr()[j]];
      d->ctrl[robot_.actuator_ids()[j]] =
          PdTorque(target[j], d->qpos[robot_.joint_qpos_adr()[j]], qd, kp_[j], kd_[j], robot_.torque_limit()[j]);
      if (implicit_) d->qfrc_applied[robot_.joint_dof_adr()[j]] = kd_[j] * qd;
    }
  }

 private:
  const RobotModel& robot_;
  const bool implicit_;
  std::vector<double> kp_, kd_;
};

}  // namespace heft::cli

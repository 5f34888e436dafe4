#include "heft/robot/robot_state.h"

#include "heft/common/math.h"

namespace heft {

void RobotStateBuffer::Allocate(int num_joints, int num_bodies) {
  root_pos.assign(3, 0.0);
  root_quat.assign(4, 0.0);
  root_quat[0] = 1.0;
  root_lin_vel.assign(3, 0.0);
  root_ang_vel.assign(3, 0.0);
  root_ang_vel_local.assign(3, 0.0);
  root_lin_vel_local.assign(3, 0.0);
  joint_pos.assign(num_joints, 0.0);
  joint_vel.assign(num_joints, 0.0);
  body_pos.assign(num_bodies * 3, 0.0);
  body_quat.assign(num_bodies * 4, 0.0);
  body_lin_vel.assign(num_bodies * 3, 0.0);
  body_ang_vel.assign(num_bodies * 3, 0.0);
}

void WriteRobotQpos(const RobotModel& robot, const double* root_pos, const double* root_quat,
                    const double* joint_pos, mjData* d) {
  double* qpos = d->qpos + robot.root_qpos_adr();
  for (int i = 0; i < 3; ++i) qpos[i] = root_pos[i];
  for (int i = 0; i < 4; ++i) qpos[3 + i] = root_quat[i];
  const auto& adr = robot.joint_qpos_adr();
  for (size_t j = 0; j < adr.size(); ++j) d->qpos[adr[j]] = joint_pos[j];
}

void WriteRobotQvel(const RobotModel& robot, const double* root_quat, const double* root_lin_vel,
                    const double* root_ang_vel_world, const double* joint_vel, mjData* d) {
  double* qvel = d->qvel + robot.root_dof_adr();
  for (int i = 0; i < 3; ++i) qvel[i] = root_lin_vel[i];
  // Free joint: angular velocity in the body frame.
  const Vec3 local = QuatFromWxyz(root_quat).conjugate() * Vec3From(root_ang_vel_world);
  for (int i = 0; i < 3; ++i) qvel[3 + i] = local[i];
  const auto& adr = robot.joint_dof_adr();
  for (size_t j = 0; j < adr.size(); ++j) d->qvel[adr[j]] = joint_vel[j];
}

void ComputeKinematics(const mjModel* m, mjData* d) {
  mj_kinematics(m, d);
  mj_comPos(m, d);
  mj_comVel(m, d);
}

void ReadRobotState(const RobotModel& robot, const mjModel* m, const mjData* d,
                    RobotStateBuffer* out) {
  const double* qpos = d->qpos + robot.root_qpos_adr();
  const double* qvel = d->qvel + robot.root_dof_adr();
  for (int i = 0; i < 3; ++i) out->root_pos[i] = qpos[i];
  // Normalized, as mj_kinematics uses it.
  const Quat q = QuatFromWxyz(qpos + 3).normalized();
  QuatToWxyz(q, out->root_quat.data());
  for (int i = 0; i < 3; ++i) out->root_lin_vel[i] = qvel[i];
  const Vec3 w_local = Vec3From(qvel + 3);
  const Vec3 w_world = q * w_local;
  const Vec3 v_local = q.conjugate() * Vec3From(qvel);
  for (int i = 0; i < 3; ++i) {
    out->root_ang_vel[i] = w_world[i];
    out->root_ang_vel_local[i] = w_local[i];
    out->root_lin_vel_local[i] = v_local[i];
  }
  const auto& qadr = robot.joint_qpos_adr();
  const auto& dadr = robot.joint_dof_adr();
  for (size_t j = 0; j < qadr.size(); ++j) {
    out->joint_pos[j] = d->qpos[qadr[j]];
    out->joint_vel[j] = d->qvel[dadr[j]];
  }
  const auto& bodies = robot.keypoint_body_ids();
  for (size_t k = 0; k < bodies.size(); ++k) {
    const int b = bodies[k];
    const double* xpos = d->xpos + 3 * b;
    for (int i = 0; i < 3; ++i) out->body_pos[3 * k + i] = xpos[i];
    for (int i = 0; i < 4; ++i) out->body_quat[4 * k + i] = d->xquat[4 * b + i];
    // cvel = [angular; linear] about subtree_com of the body's root; shift
    // the linear part to the body origin: v = v_c + w x (x - c).
    const double* cvel = d->cvel + 6 * b;
    const double* c = d->subtree_com + 3 * m->body_rootid[b];
    const Vec3 w(cvel[0], cvel[1], cvel[2]);
    const Vec3 r(xpos[0] - c[0], xpos[1] - c[1], xpos[2] - c[2]);
    const Vec3 v = Vec3(cvel[3], cvel[4], cvel[5]) + w.cross(r);
    for (int i = 0; i < 3; ++i) {
      out->body_ang_vel[3 * k + i] = w[i];
      out->body_lin_vel[3 * k + i] = v[i];
    }
  }
}

}  // namespace heft

#include "heft/motion/clip_kinematics.h"

#include <algorithm>
#include <cmath>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/robot/robot_state.h"

namespace heft {
namespace {

// World angular velocity taking q0 to q1 over dt.
Vec3 AngularVelocity(const Quat& q0, const Quat& q1, double dt) {
  Quat dq = q1 * q0.conjugate();
  if (dq.w() < 0) dq.coeffs() *= -1.0;
  const Vec3 v(dq.x(), dq.y(), dq.z());
  const double s = v.norm();
  if (s < 1e-12) return Vec3::Zero();
  const double angle = 2.0 * std::atan2(s, dq.w());
  return v / s * (angle / dt);
}

}  // namespace

void ComputeClipKinematics(const RobotModel& robot, Clip* clip, const ClipKinematicsOptions& options) {
  const int nj = robot.num_joints();
  const int nb = robot.num_keypoints();
  const int t = clip->num_frames;
  if (t < 1) ThrowError("clip '{}': field num_frames: {} (need at least 1)", clip->name, t);
  if (static_cast<int>(clip->joint_pos.size()) != t * nj) {
    ThrowError("clip '{}': array joint_pos: has {} values, expected {} frames x {} joints of robot {}",
               clip->name, clip->joint_pos.size(), t, nj, robot.name());
  }
  clip->joint_names = robot.joint_names();
  clip->body_names = robot.keypoint_names();
  clip->root_lin_vel.resize(t * 3, 0.0);
  clip->root_ang_vel.resize(t * 3, 0.0);
  clip->joint_vel.resize(t * nj, 0.0);
  clip->body_pos.assign(t * nb * 3, 0.0);
  clip->body_quat.assign(t * nb * 4, 0.0);
  clip->body_lin_vel.assign(t * nb * 3, 0.0);
  clip->body_ang_vel.assign(t * nb * 3, 0.0);
  clip->foot_contact.assign(t * 2, 0);

  // Normalize root quaternions.
  for (int f = 0; f < t; ++f) {
    Quat q = QuatFromWxyz(&clip->root_quat[4 * f]).normalized();
    if (f > 0 && q.dot(QuatFromWxyz(&clip->root_quat[4 * (f - 1)])) < 0) q.coeffs() *= -1.0;
    QuatToWxyz(q, &clip->root_quat[4 * f]);
  }

  if (options.differentiate_velocities && t > 1) {
    const double dt = 1.0 / clip->fps;
    for (int f = 0; f < t; ++f) {
      const int a = std::max(0, f - 1);
      const int b = std::min(t - 1, f + 1);
      const double span = (b - a) * dt;
      for (int i = 0; i < 3; ++i) {
        clip->root_lin_vel[3 * f + i] = (clip->root_pos[3 * b + i] - clip->root_pos[3 * a + i]) / span;
      }
      const Vec3 w = AngularVelocity(QuatFromWxyz(&clip->root_quat[4 * a]),
                                     QuatFromWxyz(&clip->root_quat[4 * b]), span);
      for (int i = 0; i < 3; ++i) clip->root_ang_vel[3 * f + i] = w[i];
      for (int j = 0; j < nj; ++j) {
        clip->joint_vel[f * nj + j] = (clip->joint_pos[b * nj + j] - clip->joint_pos[a * nj + j]) / span;
      }
    }
  }

  // Forward kinematics through the same path the simulator reads.
  const mjModel* m = robot.model();
  mjData* d = mj_makeData(m);
  RobotStateBuffer state;
  state.Allocate(nj, nb);
  for (int f = 0; f < t; ++f) {
    WriteRobotQpos(robot, &clip->root_pos[3 * f], &clip->root_quat[4 * f], &clip->joint_pos[f * nj], d);
    WriteRobotQvel(robot, &clip->root_quat[4 * f], &clip->root_lin_vel[3 * f],
                   &clip->root_ang_vel[3 * f], &clip->joint_vel[f * nj], d);
    ComputeKinematics(m, d);
    ReadRobotState(robot, m, d, &state);
    std::copy(state.body_pos.begin(), state.body_pos.end(), clip->body_pos.begin() + f * nb * 3);
    std::copy(state.body_quat.begin(), state.body_quat.end(), clip->body_quat.begin() + f * nb * 4);
    std::copy(state.body_lin_vel.begin(), state.body_lin_vel.end(), clip->body_lin_vel.begin() + f * nb * 3);
    std::copy(state.body_ang_vel.begin(), state.body_ang_vel.end(), clip->body_ang_vel.begin() + f * nb * 3);
  }
  mj_deleteData(d);

  // Foot contacts: near the foot's lowest height and slow horizontally.
  for (int side = 0; side < 2; ++side) {
    const int k = robot.foot_keypoints()[side];
    double lowest = 1e9;
    for (int f = 0; f < t; ++f) lowest = std::min(lowest, clip->body_pos[(f * nb + k) * 3 + 2]);
    for (int f = 0; f < t; ++f) {
      const double* p = &clip->body_pos[(f * nb + k) * 3];
      const double* v = &clip->body_lin_vel[(f * nb + k) * 3];
      const double speed = std::hypot(v[0], v[1]);
      clip->foot_contact[2 * f + side] =
          (p[2] - lowest < options.contact_height_m && speed < options.contact_speed_mps) ? 1 : 0;
    }
  }
}

}  // namespace heft

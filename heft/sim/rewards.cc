#include "heft/sim/rewards.h"

#include <cmath>

#include "heft/common/math.h"

namespace heft {

const std::array<std::string, kNumRewardTerms>& RewardTermNames() {
  static const std::array<std::string, kNumRewardTerms> names = {
      "root_position",          "root_rotation",
      "root_linear_velocity",   "root_angular_velocity",
      "keypoint_position",      "keypoint_linear_velocity",
      "keypoint_rotation",      "keypoint_angular_velocity",
      "joint_position",         "joint_velocity",
      "survival",               "joint_velocity_regularizer",
      "action_rate_regularizer", "reference_foot_air_time",
      "dense_foot_contact",     "joint_position_limit",
      "joint_torque_limit"};
  return names;
}

RewardParams RewardParams::FromConfig(const config::RewardConfig& c) {
  RewardParams p;
  const config::TrackingTerm* tracking[kNumTrackingTerms] = {
      &c.root_position(),        &c.root_rotation(),          &c.root_linear_velocity(),
      &c.root_angular_velocity(), &c.keypoint_position(),     &c.keypoint_linear_velocity(),
      &c.keypoint_rotation(),    &c.keypoint_angular_velocity(), &c.joint_position(),
      &c.joint_velocity()};
  for (int k = 0; k < kNumTrackingTerms; ++k) {
    p.weight[k] = tracking[k]->weight();
    p.sigma[k] = tracking[k]->sigma();
  }
  p.weight[kSurvival] = c.survival().weight();
  p.weight[kJointVelocityRegularizer] = c.joint_velocity_regularizer().weight();
  p.weight[kActionRateRegularizer] = c.action_rate_regularizer().weight();
  p.weight[kReferenceFootAirTime] = c.reference_foot_air_time().weight();
  p.weight[kDenseFootContact] = c.dense_foot_contact().weight();
  p.weight[kJointPositionLimit] = c.joint_position_limit().weight();
  p.weight[kJointTorqueLimit] = c.joint_torque_limit().weight();
  p.soft_joint_limit_fraction = c.soft_joint_limit_fraction();
  p.soft_torque_limit_fraction = c.soft_torque_limit_fraction();
  p.max_air_time_s = c.max_air_time_s();
  p.foot_height_scale_m = c.foot_height_scale_m();
  return p;
}

void TrackingErrors(const RewardInputs& in, double* e) {
  const FrameView& x = in.robot;
  const FrameView& r = in.reference;
  const Quat q = QuatFromWxyz(x.root_quat);
  const Quat qr = QuatFromWxyz(r.root_quat);
  const Vec3 p = Vec3From(x.root_pos);
  const Vec3 pr = Vec3From(r.root_pos);
  const Quat q_inv = q.conjugate();
  const Quat qr_inv = qr.conjugate();

  // e = ||p_root - p_root_ref||
  e[kRootPosition] = (p - pr).norm();
  // e = ||Log(q^-1 q_ref)||
  e[kRootRotation] = RelativeAngle(q, qr);
  // e = ||R^T v - R_ref^T v_ref||
  e[kRootLinearVelocity] = (q_inv * Vec3From(x.root_lin_vel) - qr_inv * Vec3From(r.root_lin_vel)).norm();
  // e = ||R^T w - R_ref^T w_ref||
  e[kRootAngularVelocity] = (q_inv * Vec3From(x.root_ang_vel) - qr_inv * Vec3From(r.root_ang_vel)).norm();

  // Keypoints: e = K^-1 sum_j ||.||
  const int nk = in.num_keypoints;
  double pos = 0, vel = 0, rot = 0, ang = 0;
  for (int j = 0; j < nk; ++j) {
    const Vec3 xj = q_inv * (Vec3From(x.body_pos + 3 * j) - p);
    const Vec3 xrj = qr_inv * (Vec3From(r.body_pos + 3 * j) - pr);
    pos += (xj - xrj).norm();
    vel += (Vec3From(x.body_lin_vel + 3 * j) - Vec3From(r.body_lin_vel + 3 * j)).norm();
    const Quat qj = q_inv * QuatFromWxyz(x.body_quat + 4 * j);
    const Quat qrj = qr_inv * QuatFromWxyz(r.body_quat + 4 * j);
    rot += RelativeAngle(qj, qrj);
    ang += (Vec3From(x.body_ang_vel + 3 * j) - Vec3From(r.body_ang_vel + 3 * j)).norm();
  }
  e[kKeypointPosition] = pos / nk;
  e[kKeypointLinearVelocity] = vel / nk;
  e[kKeypointRotation] = rot / nk;
  e[kKeypointAngularVelocity] = ang / nk;

  // Joints: e = n_q^-1 sum_l |.|
  const int nq = in.num_joints;
  double jp = 0, jv = 0;
  for (int l = 0; l < nq; ++l) {
    jp += std::abs(x.joint_pos[l] - r.joint_pos[l]);
    jv += std::abs(x.joint_vel[l] - r.joint_vel[l]);
  }
  e[kJointPosition] = jp / nq;
  e[kJointVelocity] = jv / nq;
}

double ComputeRewards(const RewardParams& p, const RewardInputs& in, double* terms) {
  double e[kNumTrackingTerms];
  TrackingErrors(in, e);
  // r_k = w_k exp(-e_k / sigma_k)
  for (int k = 0; k < kNumTrackingTerms; ++k) terms[k] = p.weight[k] * std::exp(-e[k] / p.sigma[k]);

  // r = 1 while not terminated.
  terms[kSurvival] = in.terminated ? 0.0 : p.weight[kSurvival];

  const int nq = in.num_joints;
  double qd2 = 0, da2 = 0, limit = 0, torque = 0;
  for (int l = 0; l < nq; ++l) {
    // r = -sum qd^2
    qd2 += in.robot.joint_vel[l] * in.robot.joint_vel[l];
    // r = -||a_t - a_{t-1}||^2
    const double da = in.action[l] - in.previous_action[l];
    da2 += da * da;
    // Soft limits: centred fraction f of the range.
    const double lo = in.joint_lower[l], hi = in.joint_upper[l];
    const double mid = 0.5 * (lo + hi), half = 0.5 * (hi - lo) * p.soft_joint_limit_fraction;
    const double q = in.robot.joint_pos[l];
    const double violation = std::max(0.0, q - (mid + half)) + std::max(0.0, (mid - half) - q);
    limit += violation / (hi - lo);
    const double tl = in.torque_limit[l];
    torque += std::max(0.0, std::abs(in.torque[l]) - p.soft_torque_limit_fraction * tl) / tl;
  }
  terms[kJointVelocityRegularizer] = -p.weight[kJointVelocityRegularizer] * qd2;
  terms[kActionRateRegularizer] = -p.weight[kActionRateRegularizer] * da2;
  terms[kJointPositionLimit] = -p.weight[kJointPositionLimit] * limit;
  terms[kJointTorqueLimit] = -p.weight[kJointTorqueLimit] * torque;

  double air = 0, contact = 0;
  for (int f = 0; f < 2; ++f) {
    const bool robot_contact = in.robot.foot_contact[f] != 0;
    const bool ref_contact = in.reference.foot_contact[f] != 0;
    if (in.touchdown[f] && ref_contact) air += std::min(in.air_time_s[f], p.max_air_time_s);
    if (robot_contact != ref_contact) {
      contact -= 1.0;
    } else {
      const int k = in.foot_keypoint[f];
      const double dz = std::abs(in.robot.body_pos[3 * k + 2] - in.reference.body_pos[3 * k + 2]);
      contact -= std::min(1.0, dz / p.foot_height_scale_m);
    }
  }
  terms[kReferenceFootAirTime] = p.weight[kReferenceFootAirTime] * air;
  terms[kDenseFootContact] = p.weight[kDenseFootContact] * 0.5 * contact;

  double total = 0;
  for (int k = 0; k < kNumRewardTerms; ++k) total += terms[k];
  return total;
}

}  // namespace heft

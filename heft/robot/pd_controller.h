// Joint-space PD with torque clipping, the robot's low-level controller.
#pragma once

namespace heft {

// tau = clip(kp * (q_target - q) - kd * qd, -limit, limit).
inline double PdTorque(double q_target, double q, double qd, double kp, double kd,
                       double limit) {
  const double tau = kp * (q_target - q) - kd * qd;
  return tau > limit ? limit : (tau < -limit ? -limit : tau);
}

// q_target = default + scale * clip(action, -clip, clip).
inline double ActionToTarget(double action, double default_pos, double scale, double clip) {
  const double a = action > clip ? clip : (action < -clip ? -clip : action);
  return default_pos + scale * a;
}

}  // namespace heft

// How a policy action becomes a joint-position target (EnvConfig.action),
// in one place for training (TrackingEnv), deployment (the teleop gateway)
// and the built-in reference followers.
#pragma once

#include <string>

#include "heft/common/error.h"
#include "heft/env.pb.h"
#include "heft/robot/pd_controller.h"
#include "heft/robot/robot_model.h"

namespace heft {

// The joint's action scale: the RobotSpec's times action.scale_multiplier.
inline double ActionScale(const config::ActionConfig& c, const RobotModel& robot, int j) {
  return robot.action_scale()[j] * c.scale_multiplier();
}

// What a zero action targets: the default pose (the paper's) or the raw
// reference's current joint position (RAW_REFERENCE residual actions).
inline double ActionOffset(const config::ActionConfig& c, const RobotModel& robot, int j, const double* q_ref_raw) {
  return c.offset() == config::ActionConfig::RAW_REFERENCE ? q_ref_raw[j] : robot.default_pos()[j];
}

// q* = offset + scale * clip(a, +-action_clip).
inline double JointTargetForAction(const config::ActionConfig& c, const RobotModel& robot, int j, double action,
                                   const double* q_ref_raw) {
  return ActionToTarget(action, ActionOffset(c, robot, j, q_ref_raw), ActionScale(c, robot, j),
                        robot.spec().action_clip());
}

// The action whose target is `q_target` (unclipped): (q* - offset) / scale.
inline double ActionForJointTarget(const config::ActionConfig& c, const RobotModel& robot, int j, double q_target,
                                   const double* q_ref_raw) {
  return (q_target - ActionOffset(c, robot, j, q_ref_raw)) / ActionScale(c, robot, j);
}

// A policy runs only under the action mapping it was trained with: throws
// heft::Error naming `source` and both mappings if `trained` and `used`
// differ (a RAW_REFERENCE policy commanded as DEFAULT_POSE, or the reverse,
// puts its targets on the wrong pose).
inline void CheckActionConfigMatches(const config::ActionConfig& trained, const config::ActionConfig& used,
                                     const std::string& source) {
  if (trained.offset() != used.offset() || trained.scale_multiplier() != used.scale_multiplier()) {
    ThrowError("{}: field action: trained with offset {} scale_multiplier {}, but this env uses offset {} "
               "scale_multiplier {}",
               source, config::ActionConfig::Offset_Name(trained.offset()), trained.scale_multiplier(),
               config::ActionConfig::Offset_Name(used.offset()), used.scale_multiplier());
  }
}

}  // namespace heft

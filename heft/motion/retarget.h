// Retargeting a human motion to a robot: scaled keypoint IK on MuJoCo
// kinematics (damped least squares, warm-started frame to frame), joint
// limits respected, feet put on the ground (neither floating nor
// penetrating), foot contacts labeled.
#pragma once

#include <functional>
#include <string>

#include "heft/motion.pb.h"
#include "heft/motion/clip.h"
#include "heft/motion/human_motion.h"
#include "heft/robot/robot_model.h"

namespace heft {

struct RetargetQuality {
  int frames = 0;
  // Mean distance between scaled source keypoints and robot bodies (m).
  double mean_keypoint_error_m = 0;
  // Deepest foot penetration below the floor over the clip (m, >= 0).
  double max_penetration_m = 0;
  // Mean horizontal speed of feet labeled in contact (m/s).
  double foot_skate_mps = 0;
  // Frames x joints outside the joint range (must be 0).
  int joint_limit_violations = 0;
  // Frames x joints clamped at a limit by the IK (informative).
  int joint_limit_hits = 0;
  double scale = 1.0;
  std::string Summary() const;
};

// Loads configs/retarget/*.textproto; validates that every pair names a
// source joint/robot body that exists when checked by Retarget().
config::RetargetConfig LoadRetargetConfig(const std::string& path);

// Retargets `human` onto `robot`. Throws heft::Error naming the config field
// if a pair's source joint or robot body does not exist. `progress` (may be
// empty) is called with (frames done, total).
Clip Retarget(const RobotModel& robot, const HumanMotion& human, const config::RetargetConfig& config,
              RetargetQuality* quality, const std::function<void(int, int)>& progress = {});

}  // namespace heft

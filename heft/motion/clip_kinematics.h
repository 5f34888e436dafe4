// Completing a clip from its root poses and joint positions: velocities by
// finite differences, keypoint body poses and velocities by MuJoCo forward
// kinematics, and foot-contact labels.
#pragma once

#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

struct ClipKinematicsOptions {
  // Recompute root and joint velocities by central differences.
  bool differentiate_velocities = true;
  // A foot is labeled in contact when its body is within this height of its
  // lowest height in the clip... (m)
  double contact_height_m = 0.04;
  // ...and moves slower than this horizontally (m/s).
  double contact_speed_mps = 0.3;
};

// Fills root/joint velocities (optionally), body arrays and foot contacts
// from root_pos, root_quat and joint_pos. Sets joint_names/body_names from
// the robot. Throws heft::Error if the clip's joint count does not match.
void ComputeClipKinematics(const RobotModel& robot, Clip* clip,
                           const ClipKinematicsOptions& options = {});

}  // namespace heft

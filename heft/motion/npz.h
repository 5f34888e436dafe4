// The npz layout used by BeyondMimic/HEFT-style trackers, read and written
// with libzip: fps (scalar), joint_pos [T,J], joint_vel [T,J], body_pos_w
// [T,B,3], body_quat_w [T,B,4] (w x y z), body_lin_vel_w [T,B,3],
// body_ang_vel_w [T,B,3]; body 0 is the root. heft also writes joint_names
// and body_names (unicode arrays) and foot_contact [T,2] (uint8); readers
// accept files without them.
#pragma once

#include <string>

#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

// Writes `clip` (root as body 0, then the keypoint bodies) as float64
// arrays. Throws heft::Error naming the path if it cannot write.
void WriteNpz(const std::string& path, const Clip& clip);

// Reads an npz. Joint/body names come from the file, or from `robot` when
// the file has none (then the array shapes must match the robot). Throws
// heft::Error naming the file and the array on a missing array, a wrong
// shape or dtype, or a corrupt archive.
Clip ReadNpz(const std::string& path, const RobotModel* robot);

}  // namespace heft

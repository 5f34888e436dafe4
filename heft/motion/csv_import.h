// Unitree-convention CSV motions (BONES-SEED ships G1 CSVs): per row root
// position (3), root orientation (4 quaternion or 3 Euler values), then the
// robot's joint angles in its actuator order.
#pragma once

#include <string>

#include "heft/motion.pb.h"
#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

// Imports a CSV file into a clip at config.fps (not resampled; see
// ResampleClip), completed by ComputeClipKinematics. Blank lines are skipped;
// quaternions are normalized; positions are scaled by length_scale and joint
// (and Euler) angles converted from degrees if config.degrees. The clip is
// named after the file's stem. Throws heft::Error
// "PATH:LINE: expected N columns, got M", "PATH:LINE: column C (joint X):
// 'abc' is not a number", and on bad config fields or an empty file.
Clip ImportUnitreeCsv(const std::string& path, const RobotModel& robot, const config::CsvImportConfig& config);

// Resamples root pose and joint positions to `fps` (linear / slerp) at
// times k / fps inside the clip, and recomputes velocities and body arrays.
// Throws heft::Error if fps <= 0 or the clip's arrays do not match robot.
Clip ResampleClip(const RobotModel& robot, const Clip& clip, double fps);

}  // namespace heft

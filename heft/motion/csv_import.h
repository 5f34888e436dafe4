// Unitree-convention CSV motions (BONES-SEED ships G1 CSVs): per row root
// position (3), root orientation (4 quaternion or 3 Euler values), then the
// robot's joint angles in its actuator order.
#pragma once

#include <string>

#include "heft/motion.pb.h"
#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

// Imports a CSV file into a clip (not yet resampled or completed; see
// ResampleClip and ComputeClipKinematics). Throws heft::Error
// "PATH:LINE: expected N columns, got M" and similar.
Clip ImportUnitreeCsv(const std::string& path, const RobotModel& robot, const config::CsvImportConfig& config);

// Resamples root pose and joint positions to `fps` (linear / slerp) and
// recomputes velocities and body arrays.
Clip ResampleClip(const RobotModel& robot, const Clip& clip, double fps);

}  // namespace heft

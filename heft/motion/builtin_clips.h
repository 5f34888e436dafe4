// Built-in reference clips, so the simulator runs with no motion library:
// a standing clip and a procedural squat-and-sway clip.
#pragma once

#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

// The robot standing still at its init pose for `seconds` (50 Hz).
Clip MakeStandingClip(const RobotModel& robot, double seconds, double fps = 50.0);

// Feet planted, the robot squats (period 4 s, depth `squat_rad` of hip
// pitch), swings its arms in opposition and turns its waist. The root height
// follows the legs so the feet stay on the floor. Joints stay inside the
// central 90% of their ranges.
Clip MakeSquatSwayClip(const RobotModel& robot, double seconds, double squat_rad = 0.25,
                       double fps = 50.0);

}  // namespace heft

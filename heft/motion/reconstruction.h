// Offline reconstruction of a raw VR-derived clip into a clean one (the
// role RoHM plays in the paper): drift removal anchored on foot contacts,
// smoothing, ground constraint, kinematics recomputed.
#pragma once

#include "heft/motion.pb.h"
#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

Clip ReconstructClip(const RobotModel& robot, const Clip& raw, const config::ReconstructionConfig& config);

// Final horizontal root drift of `clip` against `reference`: the xy
// distance between their start-to-end root displacements (metric e_XY).
double FinalRootDrift(const Clip& clip, const Clip& reference);

// Mean keypoint position error over frames and bodies (m).
double Mpjpe(const Clip& clip, const Clip& reference);

}  // namespace heft

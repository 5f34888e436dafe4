// Offline reconstruction of a raw VR-derived clip into a clean one (the
// role RoHM plays in the paper): drift removal anchored on foot contacts,
// smoothing, ground constraint, kinematics recomputed.
#pragma once

#include "heft/motion.pb.h"
#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

// Returns the reconstruction of `raw` (same length, fps and names; named
// raw.name without its "_raw" suffix, else raw.name + "_reconstructed"):
// (a) if remove_drift: stance feet are found on a smoothed copy from height
//     and vertical speed (drift is horizontal, so horizontal foot speed is
//     not trusted), stance intervals eroded by half the smoothing window;
//     a planar correction (yaw about the world z axis plus xy translation)
//     keeps each planted anchor foot fixed, and is applied to the root;
//     with no planted foot the correction is held;
// (b) zero-phase moving average (smoothing_window frames, shrunk at the
//     ends) of root position, root orientation and joints;
// (c) if ground_constraint: the root height is shifted so that the lowest
//     collision-geom point of the feet in contact lies on z = 0 (shift
//     interpolated across frames without contact, then smoothed);
// then kinematics and contacts (config thresholds) are recomputed. Latency,
// body-frame bias and end-effector offsets are not estimated. Throws
// heft::Error naming the field on an even or non-positive smoothing_window
// or non-positive thresholds, or if `raw` is invalid or does not match robot.
Clip ReconstructClip(const RobotModel& robot, const Clip& raw, const config::ReconstructionConfig& config);

// Final horizontal root drift of `clip` against `reference`: the xy
// distance between their start-to-end root displacements (metric e_XY),
// || (p_T - p_0)_xy(clip) - (p_T - p_0)_xy(reference) ||, each clip using
// its own last frame. Throws heft::Error if either clip has no frames.
double FinalRootDrift(const Clip& clip, const Clip& reference);

// Mean keypoint position error over frames and bodies (m):
// mean_{t,b} || x_{t,b} - x_ref_{t,b} ||. Throws heft::Error if the frame or
// body counts differ or are zero.
double Mpjpe(const Clip& clip, const Clip& reference);

}  // namespace heft

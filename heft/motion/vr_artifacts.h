// A VR artifact simulator: from a clean clip, a raw VR-like stream with
// global drift (random walk in root xy and yaw), latency, body-frame bias,
// end-effector offsets, jitter and dropouts. Parameterized and seeded; this
// is how paired raw/clean sets are made where no VR captures exist.
#pragma once

#include <cstdint>

#include "heft/motion.pb.h"
#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

// Returns the raw stream of `clean`, named clean.name + "_raw": same length,
// names and fps; body arrays, velocities and contacts recomputed by FK.
// Applied in this order: latency (raw frame f shows clean frame
// f - latency_frames, clamped to 0); constant end-effector offsets on the
// shoulder/elbow joints (uniform in +-max, clamped to the joint ranges); a
// constant root roll/pitch bias in the body frame; global drift (random walk
// in xy and yaw plus a constant-velocity bias in a random heading, applied to
// the whole body as a rotation about the start root position plus a
// translation; zero at frame 0); Gaussian jitter on root position and joints
// (clamped); dropouts (hold the previous raw frame for 1..max frames). An
// artifact whose parameters are zero is skipped, and each draws from its own
// stream of `seed`, so the result is a pure function of (clean, config,
// seed). Throws heft::Error naming the config field on a negative or
// out-of-range parameter, or if `clean` is invalid or does not match robot.
Clip SimulateVrArtifacts(const RobotModel& robot, const Clip& clean, const config::VrArtifactConfig& config,
                         uint64_t seed);

}  // namespace heft

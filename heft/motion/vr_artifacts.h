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

// Same length, names and fps as `clean`; body arrays recomputed by FK.
Clip SimulateVrArtifacts(const RobotModel& robot, const Clip& clean, const config::VrArtifactConfig& config,
                         uint64_t seed);

}  // namespace heft

// Procedural motions, so a training library exists on a machine with no
// mocap: walks at several speeds and directions, turns, backward walking,
// squats, arm swings, reaches and lifts. Kinematically plausible: joints
// inside their soft limits, the stance foot pinned (no skate), feet on the
// floor.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

enum class MotionKind { kWalk, kTurn, kSquat, kArmSwing, kReach, kLift, kStand };

struct ProceduralSpec {
  std::string name;
  MotionKind kind = MotionKind::kWalk;
  double duration_s = 8.0;
  // Walk: forward speed (m/s, negative = backward), heading of travel
  // relative to the body (rad; pi/2 = sideways left), turn rate (rad/s).
  double speed_mps = 0.5;
  double direction_rad = 0.0;
  double turn_rate_rps = 0.0;
  // Squat/lift depth, arm amplitude (0..1).
  double amplitude = 0.5;
  double period_s = 2.0;
};

Clip GenerateMotion(const RobotModel& robot, const ProceduralSpec& spec);

// A varied set of `count` specs drawn from all kinds with seeded parameters.
std::vector<ProceduralSpec> ProceduralSpecs(int count, uint64_t seed);

// Slow forward walks (0.2-0.4 m/s), for the learning benchmark.
std::vector<ProceduralSpec> SlowWalkSpecs(int count, uint64_t seed);

}  // namespace heft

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

// A 50 fps clip of spec.duration_s on `robot`, starting and ending at the
// robot's init pose, completed by ComputeClipKinematics. kWalk and kTurn
// are the same stepping gait (kTurn with speed_mps 0 turns in place);
// cyclic kinds use period_s (shortened to fit whole cycles). Joints are
// found by name (hip_pitch, hip_roll, hip_yaw, knee, ankle_pitch,
// ankle_roll, shoulder_pitch, shoulder_roll, elbow_pitch or elbow; waist_yaw
// and waist_pitch if present). Throws heft::Error naming the spec and field
// for out-of-range parameters (duration 1..600 s, |speed| <= 1.5 m/s with a
// sideways part <= 0.5 m/s, |turn rate| <= 1.5 rad/s, amplitude 0..1,
// period 0.5..60 s), or naming the robot if it lacks a needed joint or has
// an ankle layout other than pitch (y) then roll (x) on the foot body.
// Thread-safe for distinct calls (each owns its scratch mjData).
Clip GenerateMotion(const RobotModel& robot, const ProceduralSpec& spec);

// A varied set of `count` specs drawn from all kinds with seeded parameters
// (spec i depends only on seed and i). Names are unique:
// "<kind>_<variant>_<main parameter>_<index>", e.g. "walk_fwd_0.50_012".
// The variants are drawn by their share of the set (forward walks 28%,
// backward 10%, ...); with `stratified`, spec i is variant i mod 11 in
// turn (forward, backward, sideways and diagonal walks, walking turns,
// turns in place, squats, arm swings, reaches, lifts, standing), so a small
// set holds every kind: a held-out set that checks all of them. Throws
// heft::Error if count < 0.
std::vector<ProceduralSpec> ProceduralSpecs(int count, uint64_t seed, bool stratified = false);

// Slow forward walks (0.2-0.4 m/s, 6-12 s), for the learning benchmark.
// Throws heft::Error if count < 0.
std::vector<ProceduralSpec> SlowWalkSpecs(int count, uint64_t seed);

// Slow walking turns (0.15-0.3 m/s, 0.15-0.4 rad/s, left and right in
// turn, 6-12 s), for the learning benchmark's held-out set.
// Throws heft::Error if count < 0.
std::vector<ProceduralSpec> SlowTurnSpecs(int count, uint64_t seed);

}  // namespace heft

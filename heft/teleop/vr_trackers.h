// The VR tracker points (vr_frame_t SOURCE_TRACKERS) and the robot body
// each one sits on: one rule for the clips `heft vr replay` streams
// (heft/teleop/vr_stream.h) and the gateway's retargeting targets.
#pragma once

#include <string>
#include <vector>

#include "heft/robot/robot_model.h"

namespace heft {

// Tracker point names.
inline constexpr const char* kVrHead = "head";
inline constexpr const char* kVrLeftHand = "left_hand";
inline constexpr const char* kVrRightHand = "right_hand";
inline constexpr const char* kVrPelvis = "pelvis";
inline constexpr const char* kVrLeftFoot = "left_foot";
inline constexpr const char* kVrRightFoot = "right_foot";

// Where a VR tracker sits on the robot: the robot body names it reads, the
// first one present wins; no names = the root (the pelvis).
struct VrTrackerRule {
  const char* tracker;
  std::vector<std::string> bodies;
};

// head = RobotSpec head_body; hands = "<side>_hand_mimic", else the payload
// (wrist-roll) body; pelvis = the root; feet = the RobotSpec foot bodies.
// `full` adds pelvis and feet to the three points.
std::vector<VrTrackerRule> VrTrackerRules(const RobotModel& robot, bool full = true);

}  // namespace heft

#include "heft/teleop/vr_trackers.h"

#include <initializer_list>

namespace heft {

std::vector<VrTrackerRule> VrTrackerRules(const RobotModel& robot, bool full) {
  const auto& spec = robot.spec();
  auto names = [](std::initializer_list<std::string> candidates) {
    std::vector<std::string> out;
    for (const auto& c : candidates) {
      if (!c.empty()) out.push_back(c);
    }
    return out;
  };
  std::vector<VrTrackerRule> rules = {
      {kVrHead, names({spec.head_body()})},
      {kVrLeftHand, names({"left_hand_mimic", spec.payload_bodies_size() > 0 ? spec.payload_bodies(0) : ""})},
      {kVrRightHand, names({"right_hand_mimic", spec.payload_bodies_size() > 1 ? spec.payload_bodies(1) : ""})}};
  if (full) {
    rules.push_back({kVrPelvis, {}});
    rules.push_back({kVrLeftFoot, names({spec.foot_bodies_size() > 0 ? spec.foot_bodies(0) : ""})});
    rules.push_back({kVrRightFoot, names({spec.foot_bodies_size() > 1 ? spec.foot_bodies(1) : ""})});
  }
  return rules;
}

}  // namespace heft

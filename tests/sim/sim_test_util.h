// Shared fixtures for the sim tests.
#pragma once

#include <memory>
#include <vector>

#include "heft/motion/builtin_clips.h"
#include "heft/sim/action_map.h"
#include "heft/sim/env_config.h"
#include "heft/sim/vector_env.h"
#include "tests/testing/test_paths.h"

namespace heft::testing {

inline std::shared_ptr<const RobotModel> LoadRobot(const std::string& name) {
  static std::shared_ptr<const RobotModel> g1, l7;
  auto& slot = name == "g1" ? g1 : l7;
  if (!slot) slot = RobotModel::Load(RobotSpec(name));
  return slot;
}

// A deterministic config: no randomization, noise or payload, standby gains.
inline config::EnvConfig QuietConfig(const RobotModel& robot, int num_envs = 1) {
  auto c = DefaultEnvConfig(robot.spec_path());
  c.set_num_envs(num_envs);
  c.mutable_randomization()->set_enabled(false);
  c.mutable_observation_noise()->set_enabled(false);
  c.mutable_payload()->set_enabled(false);
  c.mutable_pd()->set_gain_set(config::PdConfig::STANDBY);
  return c;
}

inline std::shared_ptr<MotionSet> StandAndSway(const RobotModel& robot, double seconds = 8.0) {
  auto m = std::make_shared<MotionSet>();
  m->Add(std::make_shared<Clip>(MakeStandingClip(robot, seconds)));
  m->Add(std::make_shared<Clip>(MakeSquatSwayClip(robot, seconds)));
  return m;
}

// Actions whose PD target is q under the paper's mapping (a = (q - default) / scale).
inline std::vector<float> ActionsFor(const RobotModel& robot, const double* q) {
  const config::ActionConfig paper;
  std::vector<float> a(robot.num_joints());
  for (int j = 0; j < robot.num_joints(); ++j) a[j] = static_cast<float>(ActionForJointTarget(paper, robot, j, q[j], q));
  return a;
}

}  // namespace heft::testing

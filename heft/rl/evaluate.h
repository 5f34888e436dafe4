// Evaluating a policy on a motion set in simulation: every motion from its
// first frame to its end (or an early termination), noise and
// randomization off. Reports the paper's success rate and MPJPE (the full
// protocol, with splits, payload sweeps and tables, is `heft eval`).
#pragma once

#include <functional>
#include <memory>

#include "heft/env.pb.h"
#include "heft/motion/motion_set.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/vector_env.h"

namespace heft {

struct EvalResult {
  int rollouts = 0;
  int successes = 0;
  double success_rate = 0;
  // Mean keypoint position error over evaluated frames and the 13 bodies (m).
  double mpjpe_m = 0;
  long long frames = 0;
};

struct EvalOptions {
  // > 0: this fixed total load (kg), split evenly, straight down.
  double payload_kg = 0.0;
  // Keep domain randomization on (each rollout its own seeded draw), e.g.
  // to get distinct rollouts of a deterministic policy on one clip.
  bool randomize = false;
  uint64_t seed = 1;
};

// `policy(env, actions)` fills actions [num_envs][num_joints] from the env's
// current observations.
EvalResult EvaluatePolicy(const config::EnvConfig& env_config, std::shared_ptr<const RobotModel> robot,
                          std::shared_ptr<const MotionSet> motions,
                          const std::function<void(const VectorEnv&, float*)>& policy,
                          const EvalOptions& options = {});

}  // namespace heft

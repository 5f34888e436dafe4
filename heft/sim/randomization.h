// Domain randomization: friction, link mass and COM, PD gains, armature,
// action delay and pushes, resampled per episode from the env's own Rng.
#pragma once

#include <vector>

#include <mujoco/mujoco.h>

#include "heft/common/rng.h"
#include "heft/env.pb.h"
#include "heft/robot/robot_model.h"

namespace heft {

// One episode's sampled values (also reported in privileged observations).
struct RandomizationState {
  double friction_scale = 1.0;
  // Total mass after scaling / nominal total mass.
  double mass_ratio = 1.0;
  double com_offset[3] = {0, 0, 0};
  double armature_scale = 1.0;
  int action_delay_substeps = 0;
  std::vector<double> kp_scale;  // per joint
  std::vector<double> kd_scale;  // per joint

  void Allocate(int num_joints);
};

class DomainRandomizer {
 public:
  DomainRandomizer(const config::RandomizationConfig& config, const RobotModel& robot);

  // Restores `m` from the robot's nominal model, then (when enabled) samples
  // and applies a new state. `extra_damping` (per joint, implicit-PD mode)
  // is added to the dof damping after scaling: pass kd * kd_scale.
  // Allocation-free after the first call. `strength` in [0, 1] (the
  // disturbance curriculum) scales each draw about its nominal value: scales
  // about 1, the COM offset and the action delay about 0. The same random
  // numbers are drawn whatever the strength.
  void Sample(Rng& rng, RandomizationState* state, double strength = 1.0);
  void Apply(const RandomizationState& state, const std::vector<double>& extra_damping, mjModel* m) const;

 private:
  config::RandomizationConfig config_;
  const RobotModel& robot_;
  int com_body_ = -1;
  std::vector<double> mass_scale_;  // scratch, per body
};

}  // namespace heft

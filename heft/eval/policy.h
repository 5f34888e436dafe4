// The policy `heft eval` runs: a training checkpoint (TEACHER: the teacher's
// mean actions on S_clean + S_priv; ADAPTER or STUDENT: the student with its
// adapter, the deployed controller) or an exported deployable .policy (the
// torch-free Eigen runtime, one env row at a time). Deterministic: mean
// actions, no sampling.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "heft/env.pb.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/vector_env.h"
#include "heft/train.pb.h"

namespace heft {

class EvalPolicy {
 public:
  virtual ~EvalPolicy() = default;
  // Fills actions [env.num_envs()][num_joints] from env's observations.
  // Not thread-safe.
  virtual void Act(const VectorEnv& env, float* actions) = 0;

  const config::CheckpointManifest& manifest() const { return manifest_; }
  // The env config the policy was trained in (its observation layouts).
  const config::EnvConfig& env_config() const { return manifest_.config().env_config(); }
  // "teacher", "student" or "deployable" (an exported .policy).
  const std::string& kind() const { return kind_; }

 protected:
  config::CheckpointManifest manifest_;
  std::string kind_;
};

// Loads `path`. A file whose tensors hold no teacher (what `heft export`
// writes) runs through DeployablePolicy. `torch_threads` applies to
// checkpoints. Throws heft::Error naming `path` if the file is missing or
// corrupt, carries no env config, is for another robot than `robot`
// ("... is a policy for robot 'g1', but --robot is 'l7'"), or its
// observation layouts or joint count differ from what its own env config
// gives on `robot`.
//
// `mask_privileged`: privileged observation blocks (heft/sim/
// observation_layout.cc: root_pos_error, root_lin_vel, ...) that a teacher
// checkpoint sees at their training mean instead (zero after its
// normalizer): what the teacher does without that information. An error,
// naming the valid blocks, for an unknown block or a policy that is not a
// teacher checkpoint.
std::unique_ptr<EvalPolicy> LoadEvalPolicy(const std::string& path, const RobotModel& robot, int torch_threads = 2,
                                           const std::vector<std::string>& mask_privileged = {});

}  // namespace heft

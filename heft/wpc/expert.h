// The WPC expert: a deterministic policy that labels payload feasibility
// (Appendix "Windowed Payload Curriculum Details": the expert tracks the
// clean stream with observation noise and domain randomization disabled).
// Every expert here is torch-free (the labeler links no libtorch).
#pragma once

#include <memory>
#include <string>

#include "heft/env.pb.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/vector_env.h"
#include "heft/train.pb.h"

namespace heft {

// Fills actions [num_envs][num_joints] from a vector env's current
// observations. Implementations must be deterministic, and the actions of
// row i must depend only on row i's observations, never on other rows or
// on how many rows are live: the labeler evaluates candidate loads side by
// side in one env and relies on a rollout being a function of its own
// inputs. Not thread-safe.
class ExpertPolicy {
 public:
  virtual ~ExpertPolicy() = default;
  virtual void Act(const VectorEnv& env, float* actions) = 0;
  // The actions of the rows with active[i] != 0 (the labeler's live
  // rollouts; a linear search runs one candidate of the grid's seven at a
  // time), bit-identical to Act's; other rows may be left as they are or
  // computed. The default computes every row (Act); the experts here skip
  // the inactive ones.
  virtual void Act(const VectorEnv& env, float* actions, const uint8_t* active) { Act(env, actions); }
};

// All-zero actions: the PD target is the action offset (the default pose
// under the paper's mapping; the raw reference's joints under
// action.offset RAW_REFERENCE). For tests and farm smoke runs.
class HoldPoseExpert : public ExpertPolicy {
 public:
  void Act(const VectorEnv& env, float* actions) override;
  void Act(const VectorEnv& env, float* actions, const uint8_t* active) override;
};

// Tracks the clean reference joint by joint: the PD target of each env is
// its clean stream's joint positions at the next frame. The
// windows of a clip then differ in what they ask of the robot (tests, farm
// smoke runs).
class ReferencePoseExpert : public ExpertPolicy {
 public:
  void Act(const VectorEnv& env, float* actions) override;
  void Act(const VectorEnv& env, float* actions, const uint8_t* active) override;
};

// An expert checkpoint: its teacher's mean actions and the env config it
// was trained in (the labeler derives its rollout env from that config).
struct LoadedExpert {
  std::shared_ptr<ExpertPolicy> policy;
  config::EnvConfig env_config;
  config::CheckpointManifest manifest;
};

// Reads a training checkpoint (any phase; all phases carry the teacher)
// and wraps its teacher's mean action as an expert, without libtorch
// (DeployablePolicy::TeacherFromCheckpoint; RmaLearner's teacher mean within
// 1e-5): one row at a time on the baseline kernel, so labels never depend
// on the machine's core count, its vector units or how many candidates run
// side by side (a build with -DHEFT_DEPLOY_MARCH compiles that kernel for
// its CPU too, so a farm of mixed machines needs the portable build). Throws heft::Error naming `checkpoint_path` on a
// missing or corrupt file, a checkpoint for another robot than `robot`, or
// observation layouts or joint counts that differ from the robot's.
LoadedExpert LoadExpert(const std::string& checkpoint_path, const RobotModel& robot);

}  // namespace heft

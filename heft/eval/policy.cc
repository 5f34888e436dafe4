#include "heft/eval/policy.h"

#include "heft/common/error.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/deployable_policy.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/trainer.h"
#include "heft/sim/observation_layout.h"

namespace heft {
namespace {

// A training checkpoint through RmaLearner. The learner is sized for a
// batch, so it is rebuilt when the env's batch changes.
class CheckpointPolicy : public EvalPolicy {
 public:
  CheckpointPolicy(Checkpoint checkpoint, std::string source, const LearnerDims& dims, int torch_threads)
      : checkpoint_(std::move(checkpoint)), source_(std::move(source)), dims_(dims), torch_threads_(torch_threads) {
    manifest_ = checkpoint_.manifest;
    student_ = manifest_.phase() != config::TrainConfig::TEACHER;
    kind_ = student_ ? "student" : "teacher";
    Build(1);  // missing tensors fail now, not at the first step
  }

  void Act(const VectorEnv& env, float* actions) override {
    if (num_envs_ != env.num_envs()) Build(env.num_envs());
    learner_->ActDeterministic(ObsBatch{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()},
                               student_, actions);
  }

 private:
  void Build(int num_envs) {
    const auto& tc = checkpoint_.manifest.config();
    learner_ = std::make_unique<RmaLearner>(tc.network(), tc.ppo(), dims_, num_envs, tc.seed(), torch_threads_);
    learner_->ImportTensors(checkpoint_.tensors, source_);
    num_envs_ = num_envs;
  }

  Checkpoint checkpoint_;
  std::string source_;
  LearnerDims dims_;
  int torch_threads_ = 1;
  bool student_ = true;
  std::unique_ptr<RmaLearner> learner_;
  int num_envs_ = 0;
};

// An exported .policy: the batch-1 Eigen student + adapter, row by row.
class DeployableEvalPolicy : public EvalPolicy {
 public:
  explicit DeployableEvalPolicy(DeployablePolicy policy) : policy_(std::move(policy)) {
    manifest_ = policy_.manifest();
    kind_ = "deployable";
  }

  void Act(const VectorEnv& env, float* actions) override {
    const int dim = env.layouts().student.dim();
    HEFT_CHECK(dim == policy_.observation_dim() && env.num_joints() == policy_.action_dim());
    for (int i = 0; i < env.num_envs(); ++i) {
      policy_.Act(env.student_obs() + static_cast<size_t>(i) * dim, actions + static_cast<size_t>(i) * env.num_joints());
    }
  }

 private:
  DeployablePolicy policy_;
};

}  // namespace

std::unique_ptr<EvalPolicy> LoadEvalPolicy(const std::string& path, const RobotModel& robot, int torch_threads) {
  Checkpoint c = ReadCheckpoint(path);
  const auto& m = c.manifest;
  if (m.robot() != robot.name()) {
    ThrowError("{}: field robot: '{}': this is a policy for robot '{}', but --robot is '{}'", path, m.robot(),
               m.robot(), robot.name());
  }
  if (!m.config().has_env_config()) {
    ThrowError("{}: field config.env_config: missing; the policy does not say which env it was trained in", path);
  }
  const EnvObsLayouts layouts = BuildObsLayouts(m.config().env_config(), robot.num_joints(), robot.num_keypoints());
  bool has_teacher = false;
  for (const auto& [name, t] : c.tensors) has_teacher |= name.rfind("teacher_actor.", 0) == 0;
  if (!has_teacher) {
    // Exported: only the student's layout is carried over from training.
    if (m.student_layout() != layouts.student.Describe()) {
      ThrowError("{}: student observation layout differs from its env config's on robot '{}'", path, robot.name());
    }
    return std::make_unique<DeployableEvalPolicy>(DeployablePolicy::FromCheckpoint(c, path));
  }
  CheckCheckpointMatches(m, robot, layouts, path);
  const LearnerDims dims = LearnerDimsFor(layouts, robot.num_joints());
  return std::make_unique<CheckpointPolicy>(std::move(c), path, dims, std::max(1, torch_threads));
}

}  // namespace heft

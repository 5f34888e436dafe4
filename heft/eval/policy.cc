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
  // `masked`: privileged columns and the values they are held at.
  CheckpointPolicy(Checkpoint checkpoint, std::string source, const LearnerDims& dims, int torch_threads,
                   std::vector<std::pair<int, float>> masked)
      : checkpoint_(std::move(checkpoint)),
        source_(std::move(source)),
        dims_(dims),
        torch_threads_(torch_threads),
        masked_(std::move(masked)) {
    manifest_ = checkpoint_.manifest;
    student_ = manifest_.phase() != config::TrainConfig::TEACHER;
    kind_ = student_ ? "student" : "teacher";
    Build(1);  // missing tensors fail now, not at the first step
  }

  void Act(const VectorEnv& env, float* actions) override {
    if (num_envs_ != env.num_envs()) Build(env.num_envs());
    const float* privileged = env.privileged_obs();
    if (!masked_.empty()) {
      const size_t dim = static_cast<size_t>(dims_.privileged_obs);
      masked_obs_.assign(privileged, privileged + dim * env.num_envs());
      for (int i = 0; i < env.num_envs(); ++i) {
        for (const auto& [column, value] : masked_) masked_obs_[i * dim + column] = value;
      }
      privileged = masked_obs_.data();
    }
    learner_->ActDeterministic(ObsBatch{env.teacher_obs(), env.student_obs(), privileged, env.critic_obs()}, student_,
                               actions);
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
  std::vector<std::pair<int, float>> masked_;
  std::vector<float> masked_obs_;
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

std::unique_ptr<EvalPolicy> LoadEvalPolicy(const std::string& path, const RobotModel& robot, int torch_threads,
                                           const std::vector<std::string>& mask_privileged) {
  if (IsOnnxPath(path)) {
    // heft's own ONNX export (DeployablePolicy::Load refuses a peer's).
    DeployablePolicy d = DeployablePolicy::Load(path);
    const auto& m = d.manifest();
    if (m.robot() != robot.name()) {
      ThrowError("{}: metadata heft_manifest field robot: '{}': this is a policy for robot '{}', but --robot is '{}'",
                 path, m.robot(), m.robot(), robot.name());
    }
    if (!mask_privileged.empty()) {
      ThrowError("{}: --mask-privileged: only a teacher checkpoint sees privileged inputs (this is an ONNX export)",
                 path);
    }
    if (!m.config().has_env_config()) ThrowError("{}: metadata heft_manifest field config.env_config: missing", path);
    const EnvObsLayouts layouts = BuildObsLayouts(m.config().env_config(), robot.num_joints(), robot.num_keypoints());
    if (m.student_layout() != layouts.student.Describe() || d.observation_dim() != layouts.student.dim() ||
        d.action_dim() != robot.num_joints()) {
      ThrowError("{}: the graph ({} inputs, {} actions) or its student layout differs from its env config's on robot "
                 "'{}' ({} inputs, {} joints)",
                 path, d.observation_dim(), d.action_dim(), robot.name(), layouts.student.dim(), robot.num_joints());
    }
    return std::make_unique<DeployableEvalPolicy>(std::move(d));
  }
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
  if (!mask_privileged.empty() && (!has_teacher || m.phase() != config::TrainConfig::TEACHER)) {
    ThrowError("{}: --mask-privileged: only a teacher checkpoint sees privileged inputs (this is a {})", path,
               has_teacher ? config::TrainConfig::Phase_Name(m.phase()) + " checkpoint" : "deployable export");
  }
  if (!has_teacher) {
    // Exported: only the student's layout is carried over from training.
    if (m.student_layout() != layouts.student.Describe()) {
      ThrowError("{}: student observation layout differs from its env config's on robot '{}'", path, robot.name());
    }
    return std::make_unique<DeployableEvalPolicy>(DeployablePolicy::FromCheckpoint(c, path));
  }
  CheckCheckpointMatches(m, robot, layouts, path);
  const LearnerDims dims = LearnerDimsFor(layouts, robot.num_joints());
  std::vector<std::pair<int, float>> masked;
  if (!mask_privileged.empty()) {
    const auto mean = c.tensors.find("privileged_norm.mean");
    if (mean == c.tensors.end() || static_cast<int>(mean->second.data.size()) != layouts.privileged.dim()) {
      ThrowError("{}: --mask-privileged: the checkpoint has no privileged normalizer to hold the inputs at", path);
    }
    for (const std::string& name : mask_privileged) {
      if (!layouts.privileged.Has(name)) {
        ThrowError("--mask-privileged: '{}': not a privileged block (expected one of {})", name,
                   layouts.privileged.Names());
      }
      const ObsBlock& block = layouts.privileged.Get(name);
      for (int k = 0; k < block.dim; ++k) {
        masked.emplace_back(block.offset + k, mean->second.data[block.offset + k]);
      }
    }
  }
  return std::make_unique<CheckpointPolicy>(std::move(c), path, dims, std::max(1, torch_threads), std::move(masked));
}

}  // namespace heft

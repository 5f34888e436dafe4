#include "heft/wpc/expert.h"

#include <algorithm>

#include "heft/common/error.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/trainer.h"
#include "heft/sim/action_map.h"
#include "heft/sim/observation_layout.h"

namespace heft {
namespace {

// The teacher of a checkpoint. RmaLearner is sized for a batch, so the
// learner is built on the first Act() and rebuilt if the batch changes. It
// keeps the default masked Act (every row): a matrix product's rounding
// depends on its batch (BLAS picks its kernel by shape), so acting on the
// live rows alone would make a row's actions, and near a cap its survival,
// depend on how many candidates run beside it, that is on the thread count
// and search plan.
class CheckpointExpert : public ExpertPolicy {
 public:
  // Builds a one-env learner at once, so missing tensors or wrong shapes
  // fail at load time, not at the first rollout.
  CheckpointExpert(Checkpoint checkpoint, std::string source, const LearnerDims& dims)
      : checkpoint_(std::move(checkpoint)), source_(std::move(source)), dims_(dims) {
    Build(1);
  }

  void Act(const VectorEnv& env, float* actions) override {
    HEFT_CHECK(env.num_joints() == dims_.actions && env.layouts().teacher.dim() == dims_.teacher_obs);
    if (num_envs_ != env.num_envs()) Build(env.num_envs());
    learner_->ActDeterministic(ObsBatch{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()},
                               /*student=*/false, actions);
  }

 private:
  void Build(int num_envs) {
    const auto& tc = checkpoint_.manifest.config();
    learner_ = std::make_unique<RmaLearner>(tc.network(), tc.ppo(), dims_, num_envs, tc.seed(), /*torch_threads=*/1);
    learner_->ImportTensors(checkpoint_.tensors, source_);
    num_envs_ = num_envs;
  }

  Checkpoint checkpoint_;
  std::string source_;
  LearnerDims dims_;
  std::unique_ptr<RmaLearner> learner_;
  int num_envs_ = 0;
};

}  // namespace

void HoldPoseExpert::Act(const VectorEnv& env, float* actions) {
  std::fill_n(actions, static_cast<size_t>(env.num_envs()) * env.num_joints(), 0.0f);
}

void HoldPoseExpert::Act(const VectorEnv& env, float* actions, const uint8_t* active) {
  const int nq = env.num_joints();
  for (int i = 0; i < env.num_envs(); ++i) {
    if (active[i]) std::fill_n(actions + static_cast<size_t>(i) * nq, nq, 0.0f);
  }
}

namespace {

// ReferencePoseExpert's actions for the rows with active[i] != 0, or every
// row when `active` is null.
void ReferencePoseActions(const VectorEnv& env, float* actions, const uint8_t* active) {
  const RobotModel& robot = *env.shared().robot;
  const int nq = env.num_joints();
  for (int i = 0; i < env.num_envs(); ++i) {
    if (active && !active[i]) continue;
    const TrackingEnv& e = env.env(i);
    const auto& motion = env.shared().motions->motions()[e.motion()];
    const FrameView ref = ClipFrame(*motion.clean, e.frame() + 1);
    const double* q_ref_raw = ClipFrame(*motion.raw, e.frame()).joint_pos;
    // a = (q_ref - offset) / scale, so that the target is q_ref.
    for (int j = 0; j < nq; ++j) {
      actions[static_cast<size_t>(i) * nq + j] = static_cast<float>(
          ActionForJointTarget(env.shared().config.action(), robot, j, ref.joint_pos[j], q_ref_raw));
    }
  }
}

}  // namespace

void ReferencePoseExpert::Act(const VectorEnv& env, float* actions) { ReferencePoseActions(env, actions, nullptr); }

void ReferencePoseExpert::Act(const VectorEnv& env, float* actions, const uint8_t* active) {
  ReferencePoseActions(env, actions, active);
}

LoadedExpert LoadExpert(const std::string& checkpoint_path, const RobotModel& robot) {
  Checkpoint c = ReadCheckpoint(checkpoint_path);
  if (c.manifest.robot() != robot.name()) {
    ThrowError("{}: field robot: the expert checkpoint is for robot '{}', but the labeler runs '{}'", checkpoint_path,
               c.manifest.robot(), robot.name());
  }
  if (!c.manifest.config().has_env_config()) {
    ThrowError("{}: field config.env_config: missing; the checkpoint does not say which env its expert was trained in",
               checkpoint_path);
  }
  LoadedExpert e;
  e.env_config = c.manifest.config().env_config();
  e.manifest = c.manifest;
  const EnvObsLayouts layouts = BuildObsLayouts(e.env_config, robot.num_joints(), robot.num_keypoints());
  CheckCheckpointMatches(c.manifest, robot, layouts, checkpoint_path);
  e.policy = std::make_shared<CheckpointExpert>(std::move(c), checkpoint_path, LearnerDimsFor(layouts, robot.num_joints()));
  return e;
}

}  // namespace heft

#include "heft/wpc/expert.h"

#include <algorithm>
#include <vector>

#include "heft/common/error.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/checkpoint_match.h"
#include "heft/rl/deployable_policy.h"
#include "heft/sim/action_map.h"
#include "heft/sim/observation_layout.h"

namespace heft {
namespace {

// The teacher of a checkpoint, torch-free (DeployablePolicy::
// TeacherFromCheckpoint): each row's actions come from its own
// matrix-vector products, so they never depend on the other rows or on how
// many are live, and the masked Act computes the live rows alone.
// `encoder_inputs`: the privileged columns the teacher reads (all of them,
// or none for a teacher without an encoder, latent_dim 0).
class CheckpointExpert : public ExpertPolicy {
 public:
  CheckpointExpert(DeployablePolicy teacher, int teacher_dim, int privileged_dim, int encoder_inputs)
      : teacher_(std::move(teacher)), teacher_dim_(teacher_dim), privileged_dim_(privileged_dim),
        encoder_inputs_(encoder_inputs), row_(teacher_dim + encoder_inputs) {}

  void Act(const VectorEnv& env, float* actions) override { Act(env, actions, nullptr); }
  void Act(const VectorEnv& env, float* actions, const uint8_t* active) override {
    HEFT_CHECK(env.num_joints() == teacher_.action_dim() && env.layouts().teacher.dim() == teacher_dim_ &&
               env.layouts().privileged.dim() == privileged_dim_);
    const float* teacher = env.teacher_obs();
    const float* privileged = env.privileged_obs();
    for (int i = 0; i < env.num_envs(); ++i) {
      if (active != nullptr && !active[i]) continue;
      std::copy_n(teacher + static_cast<size_t>(i) * teacher_dim_, teacher_dim_, row_.begin());
      if (encoder_inputs_ > 0) {
        std::copy_n(privileged + static_cast<size_t>(i) * privileged_dim_, encoder_inputs_,
                    row_.begin() + teacher_dim_);
      }
      teacher_.Act(row_.data(), actions + static_cast<size_t>(i) * env.num_joints());
    }
  }

 private:
  DeployablePolicy teacher_;
  int teacher_dim_, privileged_dim_, encoder_inputs_;
  std::vector<float> row_;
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
  // The baseline kernel on every machine: a label near a cap can turn on
  // the last bit of an action, and the vector kernels round differently.
  DeployablePolicy teacher = DeployablePolicy::TeacherFromCheckpoint(c, checkpoint_path, EncoderHiddenColumns(layouts),
                                                                     GemvKernel::kBaseline);
  // A teacher without an encoder (latent_dim 0) reads no privileged inputs.
  const int encoder_inputs = teacher.latent_dim() > 0 ? layouts.privileged.dim() : 0;
  if (teacher.observation_dim() != layouts.teacher.dim() + encoder_inputs) {
    ThrowError("{}: the teacher takes {} normalized inputs, the env's teacher and privileged layouts give {} + {}",
               checkpoint_path, teacher.observation_dim(), layouts.teacher.dim(), encoder_inputs);
  }
  e.policy = std::make_shared<CheckpointExpert>(std::move(teacher), layouts.teacher.dim(), layouts.privileged.dim(),
                                                encoder_inputs);
  return e;
}

}  // namespace heft

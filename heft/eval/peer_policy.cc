#include "heft/eval/peer_policy.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/rl/deployable_policy.h"

namespace heft {
namespace {

class PeerEvalPolicy : public EvalPolicy {
 public:
  PeerEvalPolicy(DeployablePolicy policy, PeerDeployment deployment)
      : policy_(std::move(policy)), d_(std::move(deployment)) {
    kind_ = "peer";
  }

  void Act(const VectorEnv& env, float* actions) override {
    const int n = env.num_envs(), nj = env.num_joints();
    HEFT_CHECK(nj == policy_.action_dim());
    // The model the env runs (heft's, or another MJCF of the robot under
    // heft eval --model): its state addresses and its kinematics.
    const std::shared_ptr<const RobotModel>& env_robot = env.shared().robot;
    if (static_cast<int>(envs_.size()) != n || env_robot.get() != envs_robot_) {
      envs_.clear();
      for (int i = 0; i < n; ++i) envs_.push_back(std::make_unique<PerEnv>(env_robot, d_));
      envs_robot_ = env_robot.get();
    }
    const RobotModel& robot = *env_robot;
    for (int i = 0; i < n; ++i) {
      PerEnv& e = *envs_[i];
      const TrackingEnv& te = env.env(i);
      // The first step of an episode: no previous action, no history.
      if (te.episode_step() == 0) e.obs.Reset();
      const mjData* data = te.data();
      for (int j = 0; j < nj; ++j) {
        e.q[j] = data->qpos[robot.joint_qpos_adr()[j]];
        e.dq[j] = data->qvel[robot.joint_dof_adr()[j]];
      }
      PeerState state;
      state.root_pos = data->qpos + robot.root_qpos_adr();
      state.root_quat = data->qpos + robot.root_qpos_adr() + 3;
      // A free joint's qvel: world-frame linear, body-frame angular.
      state.root_lin_vel = data->qvel + robot.root_dof_adr();
      state.root_ang_vel = data->qvel + robot.root_dof_adr() + 3;
      state.joint_pos = e.q.data();
      state.joint_vel = e.dq.data();
      const Clip& raw = *(*env.shared().motions)[te.motion()].raw;
      const float* obs = e.obs.Build(state, ClipFrame(raw, std::min(te.frame(), raw.num_frames - 1)));
      float* a = actions + static_cast<size_t>(i) * nj;
      policy_.Act(obs, a);
      e.obs.SetLastAction(a);
    }
  }

  void SetManifest(const config::CheckpointManifest& m) { manifest_ = m; }

 private:
  struct PerEnv {
    PerEnv(std::shared_ptr<const RobotModel> robot, const PeerDeployment& d)
        : obs(robot, d), q(robot->num_joints()), dq(robot->num_joints()) {}
    PeerObservation obs;
    std::vector<double> q, dq;
  };

  DeployablePolicy policy_;
  PeerDeployment d_;
  const RobotModel* envs_robot_ = nullptr;  // the model envs_ were made for
  std::vector<std::unique_ptr<PerEnv>> envs_;
};

}  // namespace

PeerGraph PeerGraphOf(const OnnxMlpPolicy& onnx, const std::string& onnx_path) {
  PeerGraph g;
  g.path = onnx_path;
  g.observation_dim = onnx.observation_dim();
  g.action_dim = onnx.action_dim();
  g.metadata = onnx.metadata;
  return g;
}

PeerEval LoadPeerEval(const std::string& onnx_path, const std::string& deploy_yaml, const RobotModel& robot,
                      const config::EnvConfig& env_config) {
  const OnnxMlpPolicy onnx = ReadOnnxPolicy(onnx_path);
  if (onnx.has_heft_manifest) {
    ThrowError("{}: a heft export (it has a heft_manifest); run it without --deploy", onnx_path);
  }
  if (onnx.latent_dim() > 0) ThrowError("{}: a graph with an adapter is heft's layout, not a peer's", onnx_path);
  PeerDeployment d = LoadPeerDeployment(deploy_yaml, PeerGraphOf(onnx, onnx_path), robot);
  const double substeps = d.control_dt / env_config.physics_dt();
  if (std::abs(substeps - std::round(substeps)) > 1e-6 || std::round(substeps) < 1) {
    ThrowError("{}: step_dt {} s: not a whole number of heft's physics steps ({} s)", d.source, d.control_dt,
               env_config.physics_dt());
  }
  PeerEval out;
  out.robot = PeerRobot(robot, d);
  config::CheckpointManifest m;
  m.set_robot(robot.name());
  config::EnvConfig* env = m.mutable_config()->mutable_env_config();
  *env = env_config;
  env->mutable_action()->set_offset(config::ActionConfig::DEFAULT_POSE);
  env->mutable_action()->set_scale_multiplier(1.0);
  env->set_control_dt(d.control_dt);
  out.deployment = d;
  auto policy =
      std::make_unique<PeerEvalPolicy>(DeployablePolicy::FromOnnx(onnx, onnx_path, SelectGemvKernel()), std::move(d));
  policy->SetManifest(m);
  out.policy = std::move(policy);
  return out;
}

}  // namespace heft

#include "heft/eval/precision_check.h"

#include <algorithm>
#include <cmath>

#include "heft/common/error.h"
#include "heft/eval/rollout.h"
#include "heft/motion/procedural.h"
#include "heft/rl/deployable_policy.h"
#include "heft/sim/observation_layout.h"

namespace heft {

std::shared_ptr<MotionSet> PrecisionCheckClips(const RobotModel& robot, int count) {
  auto set = std::make_shared<MotionSet>();
  for (auto spec : ProceduralSpecs(count, 4242)) {
    spec.duration_s = 8.0;
    set->Add(std::make_shared<Clip>(GenerateMotion(robot, spec)));
  }
  return set;
}

std::vector<float> RecordStudentObservations(const Checkpoint& policy, const std::string& source,
                                             std::shared_ptr<const RobotModel> robot,
                                             std::shared_ptr<const MotionSet> motions, int count) {
  const auto& m = policy.manifest;
  if (!m.config().has_env_config()) ThrowError("{}: field config.env_config: missing", source);
  const EnvObsLayouts layouts = BuildObsLayouts(m.config().env_config(), robot->num_joints(), robot->num_keypoints());
  if (!m.student_layout().empty() && m.student_layout() != layouts.student.Describe()) {
    ThrowError("{}: student observation layout differs from its env config's on robot '{}'", source, robot->name());
  }
  // The baseline kernel acts, so the recorded set is the same on every CPU
  // (another kernel's float32 sums differ in the last bits, and the closed
  // loop carries that into other trajectories).
  DeployablePolicy student = DeployablePolicy::FromCheckpoint(policy, source, GemvKernel::kBaseline);
  const int dim = student.observation_dim();
  std::vector<float> recorded;
  recorded.reserve(static_cast<size_t>(count) * dim);
  // As in training: observation noise and domain randomization on (the
  // inputs spread wider than in a clean evaluation).
  RolloutOptions options;
  options.observation_noise = true;
  options.randomize = true;
  RunRollouts(
      m.config().env_config(), robot, motions,
      [&](const VectorEnv& env, float* actions) {
        for (int i = 0; i < env.num_envs(); ++i) {
          const float* o = env.student_obs() + static_cast<size_t>(i) * dim;
          if (recorded.size() < static_cast<size_t>(count) * dim) recorded.insert(recorded.end(), o, o + dim);
          student.Act(o, actions + static_cast<size_t>(i) * robot->num_joints());
        }
      },
      options);
  return recorded;
}

PrecisionError MeasurePrecisionError(const Checkpoint& policy, const std::string& source,
                                     config::TensorEncoding encoding, const std::vector<float>& observations,
                                     GemvKernel kernel) {
  if (policy.manifest.deploy_weights() != config::FLOAT32) {
    ThrowError("{}: field deploy_weights: {}: the error is measured against float32 weights; give the float32 export",
               source, config::TensorEncoding_Name(policy.manifest.deploy_weights()));
  }
  Checkpoint reduced = policy;
  QuantizeDeployable(encoding, &reduced.manifest, &reduced.tensors);
  DeployablePolicy a = DeployablePolicy::FromCheckpoint(policy, source, kernel);
  DeployablePolicy b = DeployablePolicy::FromCheckpoint(reduced, source, kernel);
  const int dim = a.observation_dim(), na = a.action_dim();
  if (observations.size() % dim != 0) {
    ThrowError("{}: {} observation values are not rows of {}", source, observations.size(), dim);
  }
  PrecisionError e;
  e.observations = static_cast<int>(observations.size() / dim);
  std::vector<float> ya(na), yb(na);
  double sum = 0;
  for (int r = 0; r < e.observations; ++r) {
    a.Act(observations.data() + static_cast<size_t>(r) * dim, ya.data());
    b.Act(observations.data() + static_cast<size_t>(r) * dim, yb.data());
    for (int j = 0; j < na; ++j) {
      const double d = std::abs(static_cast<double>(ya[j]) - yb[j]);
      e.max_action_error = std::max(e.max_action_error, d);
      sum += d;
    }
  }
  if (e.observations > 0) e.mean_action_error = sum / (static_cast<double>(e.observations) * na);
  return e;
}

}  // namespace heft

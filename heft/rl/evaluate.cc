#include "heft/rl/evaluate.h"

#include <algorithm>

#include "heft/common/math.h"

namespace heft {

EvalResult EvaluatePolicy(const config::EnvConfig& env_config, std::shared_ptr<const RobotModel> robot,
                          std::shared_ptr<const MotionSet> motions,
                          const std::function<void(const VectorEnv&, float*)>& policy, const EvalOptions& options) {
  config::EnvConfig c = env_config;
  c.mutable_randomization()->set_enabled(options.randomize);
  // Pushes stay off: they are training perturbations, not evaluation.
  c.mutable_randomization()->set_push_max_linear_mps(0.0);
  c.mutable_randomization()->set_push_max_angular_rps(0.0);
  c.mutable_observation_noise()->set_enabled(false);
  c.mutable_termination()->set_max_episode_s(1e6);
  c.set_seed(options.seed);
  auto* p = c.mutable_payload();
  p->set_enabled(options.payload_kg > 0);
  p->set_fixed_load_kg(options.payload_kg);
  p->set_global_cap_kg(std::max(options.payload_kg, 1.0));
  p->set_split_min(0.5);
  p->set_split_max(0.5);
  p->set_cone_deg(0.0);
  p->clear_caps_file();
  c.set_initial_progress(1.0);
  const int total = static_cast<int>(motions->size());
  const int batch = std::min(total, 32);
  c.set_num_envs(batch);

  EvalResult r;
  double error_sum = 0;
  long long error_count = 0;
  const int nk = robot->num_keypoints();
  for (int first = 0; first < total; first += batch) {
    VectorEnv env(c, robot, motions);
    const int n = std::min(batch, total - first);
    std::vector<uint8_t> active(batch, 0);
    for (int i = 0; i < batch; ++i) {
      // Envs past the end of the set replay the last motion, uncounted.
      env.ResetEnv(i, std::min(first + i, total - 1), 0);
      active[i] = i < n;
    }
    std::vector<float> actions(static_cast<size_t>(batch) * robot->num_joints());
    int remaining = n;
    while (remaining > 0) {
      policy(env, actions.data());
      env.Step(actions.data());
      for (int i = 0; i < n; ++i) {
        if (!active[i]) continue;
        const bool done = env.terminated()[i] || env.truncated()[i];
        if (!done) {
          // Keypoint errors against the clean reference at this frame.
          TrackingEnv& e = env.env(i);
          const FrameView ref = ClipFrame(*(*motions)[e.motion()].clean, e.frame());
          const auto& s = e.robot_state();
          for (int k = 0; k < nk; ++k) {
            error_sum += (Vec3From(&s.body_pos[3 * k]) - Vec3From(ref.body_pos + 3 * k)).norm();
          }
          error_count += nk;
          ++r.frames;
        } else {
          active[i] = 0;
          --remaining;
          ++r.rollouts;
          if (env.truncated()[i]) ++r.successes;
        }
      }
    }
  }
  r.success_rate = r.rollouts > 0 ? static_cast<double>(r.successes) / r.rollouts : 0.0;
  r.mpjpe_m = error_count > 0 ? error_sum / error_count : 0.0;
  return r;
}

}  // namespace heft

#include "heft/eval/rollout.h"

#include <algorithm>
#include <cmath>

#include "heft/common/error.h"
#include "heft/sim/env_config.h"

namespace heft {

std::vector<EvalSegment> MakeSegments(const MotionSet& motions, double segment_s) {
  std::vector<EvalSegment> out;
  for (int m = 0; m < static_cast<int>(motions.size()); ++m) {
    const Clip& clip = *motions[m].clean;
    const int last = clip.num_frames - 1;
    if (last < 1) continue;
    if (!(segment_s > 0)) {
      out.push_back({m, 0, 0, last});
      continue;
    }
    const int steps = std::max(1, static_cast<int>(std::lround(segment_s * clip.fps)));
    const int min_steps = static_cast<int>(std::lround(clip.fps));
    int k = 0;
    for (int start = 0; start < last; start += steps, ++k) {
      const int end = std::min(last, start + steps);
      if (k > 0 && end - start < min_steps) break;
      out.push_back({m, k, start, end});
    }
  }
  return out;
}

config::EnvConfig EvaluationEnvConfig(const config::EnvConfig& training, const RolloutOptions& o) {
  if (!(o.payload_kg >= 0 && o.payload_kg <= 200)) {
    ThrowError("evaluation: payload {} kg: expected a total load in [0, 200] kg", o.payload_kg);
  }
  if (o.rollouts_per_segment < 1) ThrowError("evaluation: rollouts {}: expected >= 1", o.rollouts_per_segment);
  if (o.max_envs < 1) ThrowError("evaluation: max_envs {}: expected >= 1", o.max_envs);
  config::EnvConfig c = training;
  c.mutable_randomization()->set_enabled(o.randomize);
  // Pushes stay off: they are training perturbations, not evaluation.
  c.mutable_randomization()->set_push_max_linear_mps(0.0);
  c.mutable_randomization()->set_push_max_angular_rps(0.0);
  c.mutable_observation_noise()->set_enabled(o.observation_noise);
  // The segment, not a time limit, ends a rollout.
  c.mutable_termination()->set_max_episode_s(1e6);
  // Success is the paper's (no horizontal termination; e_XY reports drift).
  UsePaperTerminations(&c);
  c.set_seed(o.seed);
  if (o.num_threads > 0) c.set_num_threads(o.num_threads);
  auto* p = c.mutable_payload();
  p->set_enabled(o.payload_kg > 0);
  p->set_curriculum(config::PayloadConfig::WINDOWED);
  p->set_fixed_load_kg(o.payload_kg);
  p->set_global_cap_kg(std::max(o.payload_kg, 1.0));
  // Split evenly, straight down.
  p->set_split_min(0.5);
  p->set_split_max(0.5);
  p->set_cone_deg(0.0);
  p->clear_caps_file();
  c.set_initial_progress(1.0);
  return c;
}

std::vector<RolloutTrace> RunRollouts(const config::EnvConfig& training, std::shared_ptr<const RobotModel> robot,
                                      std::shared_ptr<const MotionSet> motions, const BatchPolicy& policy,
                                      const RolloutOptions& options) {
  HEFT_CHECK(robot != nullptr && motions != nullptr && policy);
  config::EnvConfig c = EvaluationEnvConfig(training, options);
  const std::vector<EvalSegment> segments = MakeSegments(*motions, options.segment_s);
  const int repeats = options.rollouts_per_segment;
  const int jobs = static_cast<int>(segments.size()) * repeats;
  std::vector<RolloutTrace> out(jobs);
  if (jobs == 0) return out;
  const int batch = std::min(jobs, options.max_envs);
  c.set_num_envs(batch);
  VectorEnv env(c, robot, motions);
  // Finished rollouts keep their last frame until the next batch resets them.
  env.set_auto_reset(false);
  const int nk = robot->num_keypoints();
  std::vector<float> actions(static_cast<size_t>(batch) * robot->num_joints(), 0.0f);
  std::vector<uint8_t> active(batch, 0);

  // Records env i's current state and clean reference frame into `r`.
  auto record = [&](int i, RolloutTrace* r) {
    const TrackingEnv& e = env.env(i);
    const FrameView ref = ClipFrame(*(*motions)[e.motion()].clean, e.frame());
    const RobotStateBuffer& s = e.robot_state();
    r->AddFrame(s.root_pos.data(), s.root_quat.data(), s.root_lin_vel.data(), s.root_ang_vel.data(),
                s.body_pos.data(), ref.root_pos, ref.root_quat, ref.root_lin_vel, ref.root_ang_vel, ref.body_pos);
    // Playback (heft view): joints and the payload force on each wrist.
    double force[6];
    for (int side = 0; side < 2; ++side) std::copy_n(e.applied_force(side), 3, force + 3 * side);
    r->AddPlayback(s.joint_pos.data(), force, ref.joint_pos);
  };

  for (int first = 0; first < jobs; first += batch) {
    const int n = std::min(batch, jobs - first);
    for (int i = 0; i < batch; ++i) {
      // Envs past the last job replay it, inactive and uncounted.
      const int job = std::min(first + i, jobs - 1);
      const EvalSegment& seg = segments[job / repeats];
      env.ResetEnv(i, seg.motion, seg.start_frame);
      active[i] = i < n;
      if (i >= n) continue;
      RolloutTrace& r = out[job];
      r.motion = (*motions)[seg.motion].name;
      r.segment = seg.segment;
      r.repeat = job % repeats;
      r.load_kg = options.payload_kg;
      r.horizon = seg.horizon();
      r.num_keypoints = nk;
      r.start_frame = seg.start_frame;
      r.num_joints = robot->num_joints();
      r.control_dt_s = c.control_dt();
      record(i, &r);  // frame 0: the reset state
    }
    int remaining = n;
    while (remaining > 0) {
      policy(env, actions.data());
      env.Step(actions.data(), active.data());
      for (int i = 0; i < n; ++i) {
        if (!active[i]) continue;
        RolloutTrace& r = out[first + i];
        // A terminated step's frame is the failed state: not evaluated.
        if (env.terminated()[i]) {
          r.completed = false;
        } else {
          record(i, &r);
          if (r.evaluated_frames() < r.horizon) {
            HEFT_CHECK(!env.truncated()[i]);
            continue;
          }
          r.completed = true;
        }
        active[i] = 0;
        --remaining;
      }
    }
  }
  return out;
}

EvalMetrics EvaluatePolicy(const config::EnvConfig& training, std::shared_ptr<const RobotModel> robot,
                           std::shared_ptr<const MotionSet> motions, const BatchPolicy& policy,
                           const RolloutOptions& options) {
  return ComputeMetrics(RunRollouts(training, std::move(robot), std::move(motions), policy, options));
}

}  // namespace heft

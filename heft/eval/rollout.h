// The one evaluation path: a policy tracks every segment of a motion set in
// simulation, and each rollout's frames are recorded for heft/eval/metrics.
// Noise, domain randomization and pushes are off unless asked; the payload
// is a fixed total load split evenly between the wrist-roll links, straight
// down (Sec. "Windowed Payload Curriculum": "load denotes the total two-hand
// payload and is split evenly between the hands"), ramped in over the
// config's start_ramp_s after each reset. `heft eval`, the demo's report and
// `heft bench learn` all run through RunRollouts.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "heft/env.pb.h"
#include "heft/eval/metrics.h"
#include "heft/motion/motion_set.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/vector_env.h"

namespace heft {

// `policy(env, actions)` fills actions [env.num_envs()][num_joints] from the
// env's current observations. Called from one thread.
using BatchPolicy = std::function<void(const VectorEnv& env, float* actions)>;

// A piece of one motion: frames [start_frame, end_frame], horizon
// end_frame - start_frame control steps.
struct EvalSegment {
  int motion = 0;
  int segment = 0;  // index within the motion
  int start_frame = 0;
  int end_frame = 0;
  int horizon() const { return end_frame - start_frame; }
};

// segment_s <= 0: one segment per motion, its first frame to its last.
// Otherwise consecutive segments of round(segment_s * fps) steps; the last
// one takes what is left (dropped if under 1 s, unless it is the only one).
// Motions of one frame give no segment.
std::vector<EvalSegment> MakeSegments(const MotionSet& motions, double segment_s);

struct RolloutOptions {
  // Total two-hand load (kg), split evenly, straight down; 0 = none.
  double payload_kg = 0.0;
  // Domain randomization (each rollout its own seeded draw) and observation
  // noise; off by default. Pushes are always off.
  bool randomize = false;
  bool observation_noise = false;
  // Rollouts of each segment (identical unless randomize or noise is on).
  int rollouts_per_segment = 1;
  // See MakeSegments.
  double segment_s = 0.0;
  // Envs stepped together (the policy's batch is min(this, rollouts)).
  int max_envs = 32;
  // VectorEnv threads; 0 = the config's num_threads.
  int num_threads = 0;
  uint64_t seed = 1;
};

// The env config evaluation runs in: `training` with the options above and
// no episode time limit. Throws heft::Error on a payload outside [0, 200]
// kg or non-positive counts.
config::EnvConfig EvaluationEnvConfig(const config::EnvConfig& training, const RolloutOptions& options);

// Runs rollouts_per_segment rollouts of every segment, in segment order,
// recording frames as metrics.h defines. The results do not depend on the
// thread count. Throws heft::Error on a config/motion mismatch (see
// VectorEnv) or bad options.
std::vector<RolloutTrace> RunRollouts(const config::EnvConfig& training, std::shared_ptr<const RobotModel> robot,
                                      std::shared_ptr<const MotionSet> motions, const BatchPolicy& policy,
                                      const RolloutOptions& options = {});

// ComputeMetrics(RunRollouts(...)).
EvalMetrics EvaluatePolicy(const config::EnvConfig& training, std::shared_ptr<const RobotModel> robot,
                           std::shared_ptr<const MotionSet> motions, const BatchPolicy& policy,
                           const RolloutOptions& options = {});

}  // namespace heft

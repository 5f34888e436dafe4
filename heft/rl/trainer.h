// `heft train`: the batched tracking environment and the RMA/PPO learner in
// one process (the embedded default; the distributed learner reuses the
// learner unchanged). Checkpoints, TensorBoard logs and a progress line.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "heft/motion/motion_set.h"
#include "heft/rl/rma_learner.h"
#include "heft/sim/observation_layout.h"
#include "heft/robot/robot_model.h"
#include "heft/train.pb.h"

namespace heft {

// Parses a TrainConfig file: resolves `env`, `motions` and `run_dir`
// relative to it, loads and defaults the env config. Throws heft::Error
// naming the file and field on any problem (unknown fields included).
config::TrainConfig LoadTrainConfig(const std::string& path);

// Fills unset fields and validates. `source` names the config in messages.
void FinishTrainConfig(config::TrainConfig* config, const std::string& source);

struct TrainResult {
  int64_t iterations = 0;
  int64_t frames = 0;
  double frames_per_second = 0;
  double mean_episode_return = 0;
  double mean_episode_length = 0;
  double termination_rate = 0;  // terminated / finished episodes, last iteration
  std::string checkpoint;       // the last checkpoint written
};

// Per-iteration summary handed to an observer (benchmarks, tests).
struct IterationReport {
  int64_t iteration = 0;
  int64_t frames = 0;
  double seconds = 0;
  double mean_reward = 0;
  double mean_episode_length = 0;
  double termination_rate = 0;
  // The checkpoint written after this iteration, if any.
  std::string checkpoint;
};

// Trains config.phase() until its budget; resumes from run_dir's latest
// checkpoint of that phase, or starts from the previous phase's. `motions`
// null = load config.motions (a library) or use the built-in clips. Throws
// heft::Error on a corrupt checkpoint or one whose observation layout,
// robot or network sizes differ from the config.
TrainResult Train(const config::TrainConfig& config, std::shared_ptr<const MotionSet> motions = nullptr,
                  const std::function<void(const IterationReport&)>& observer = {});

// The learner's input and output sizes for an env's observation layouts.
LearnerDims LearnerDimsFor(const EnvObsLayouts& layouts, int num_joints);

// Loads motions for a config: the library at config.motions (its robot
// must be the env's), or the built-in standing and squat-sway clips.
std::shared_ptr<const MotionSet> LoadTrainingMotions(const config::TrainConfig& config, const RobotModel& robot);

}  // namespace heft

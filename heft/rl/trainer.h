// `heft train`: the batched tracking environment and the RMA/PPO learner in
// one process (the embedded default; the distributed learner reuses the
// learner unchanged). Checkpoints, TensorBoard logs and a progress line.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "heft/motion/motion_set.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/checkpoint_match.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/tensorboard_writer.h"
#include "heft/sim/observation_layout.h"
#include "heft/robot/robot_model.h"
#include "heft/train.pb.h"

namespace heft {

class VectorEnv;

// Parses a TrainConfig file: resolves `env`, `motions` and `run_dir`
// relative to it, loads and defaults the env config. Throws heft::Error
// naming the file and field on any problem (unknown fields included).
config::TrainConfig LoadTrainConfig(const std::string& path);

// Applies "field.path=value" overrides (heft train --set) to a loaded
// config. An override of `env` or `env_overrides` rebuilds env_config from
// them (as LoadTrainConfig does; a relative path resolves against `path`,
// the config file), so that e.g. a caps file given as
// env_overrides=["payload.caps_file=\"/abs/caps.pb\""] reaches the env.
// env_overrides=[...] replaces the file's list as a whole; env_config.*
// overrides of the same call apply after the rebuild. Throws heft::Error
// naming the override on an unknown field or bad value.
void ApplyTrainOverrides(const std::vector<std::string>& overrides, const std::string& path,
                         config::TrainConfig* config);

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

// The checkpoint a phase's training starts from: its own latest (a resume,
// *same_phase true) when config.resume(); else, after TEACHER, the previous
// phase's latest, or its best (BestCheckpointPath) with start_from_best;
// "" for a fresh teacher. Throws heft::Error naming the file or folder when
// the previous phase's checkpoint is missing.
std::string PhaseStartCheckpoint(const config::TrainConfig& config, bool* same_phase);

// The learner's input and output sizes for an env's observation layouts.
LearnerDims LearnerDimsFor(const EnvObsLayouts& layouts, int num_joints);

// Loads motions for a config: the library at config.motions (its robot
// must be the env's), or the built-in standing and squat-sway clips.
std::shared_ptr<const MotionSet> LoadTrainingMotions(const config::TrainConfig& config, const RobotModel& robot);

// ---- Shared with the distributed learner (heft/cluster) ----

// One iteration's rollout statistics (summed over the batch's steps).
struct RolloutStats {
  std::vector<double> term_sums;  // kNumRewardTerms
  double reward_sum = 0;
  int64_t samples = 0;
  int finished = 0, terminated = 0;
  // Terminated episodes by TerminationCause (index 0, kNone, stays 0);
  // causes_counted is false where the causes are not known (the cluster
  // learner's chunks carry only the counts).
  std::vector<int> causes;
  bool causes_counted = false;
  double return_sum = 0, length_sum = 0;
  double env_seconds = 0, act_seconds = 0;
  // The rest of the iteration's time outside the update: recording,
  // statistics, logging and checkpoints (the embedded trainer's profile).
  double other_seconds = 0;
  RolloutStats();
  // Adds the rewards, reward terms and finished episodes of env's last Step().
  void AddStep(const VectorEnv& env);
};

// Episode means of an iteration (kept from the last iteration that ended
// an episode).
struct EpisodeMeans {
  double mean_return = 0, mean_length = 0, termination_rate = 0;
  // Per TerminationCause: the share of finished episodes it ended (they
  // sum to termination_rate); empty when the causes were not counted.
  std::vector<double> cause_rate;
  // "root_xy 0.41 root_height 0.10 ..." for the progress line: causes with
  // a share.
  std::string DescribeCauses() const;
  void Update(const RolloutStats& r);
};

// The TensorBoard scalars of one iteration (same tags in both modes).
void LogIterationScalars(TensorBoardWriter& tb, int64_t frames, const RolloutStats& rollout, const EpisodeMeans& episodes,
                         const UpdateStats& stats, double frames_per_second, double update_seconds, double progress);

// A checkpoint of the learner's state with the full manifest.
Checkpoint MakeTrainingCheckpoint(const RobotModel& robot, const config::TrainConfig& config, const EnvObsLayouts& layouts,
                                  const RmaLearner& learner, config::TrainConfig::Phase phase, int64_t iteration,
                                  int64_t frames, double progress);

// TEACHER <- ADAPTER <- STUDENT.
config::TrainConfig::Phase PreviousPhase(config::TrainConfig::Phase phase);

// The env settings that shape what a policy learns (payload, domain
// randomization and pushes, observation noise, the disturbance curriculum,
// rewards, terminations, PD gains, physics) that differ between the env a
// checkpoint was trained in and `env`, by field name ("payload", ...). A
// phase chained from a checkpoint runs in its own config's env; `heft
// train` warns with this list, since a student cloned under another load
// or disturbance than its teacher's learns from a teacher outside its
// training.
std::vector<std::string> TrainingEnvDifferences(const config::EnvConfig& trained, const config::EnvConfig& env);

// WPC progress p of a teacher run: by frames when progress_frames (or
// max_frames) is set, else by the session's budget fraction, continuing
// from start_progress. Other phases: 1 (the full load distribution).
double TrainingProgress(const config::TrainConfig& config, int64_t frames, int64_t iterations_done, double elapsed_s,
                        double start_progress);

}  // namespace heft

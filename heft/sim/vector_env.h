// A batched tracking environment in the EnvPool manner: N envs stepped by a
// fixed thread pool into preallocated buffers, with automatic reset. No
// allocation per step. Results are bit-identical for a given seed whatever
// the thread count: each env owns its MuJoCo model/data and random stream,
// and shared state (the failure-weighted clip sampler) is only updated
// serially, in env order, between the parallel phases.
//
// Buffers are row-major [num_envs][dim] float32. After Step(), rows of envs
// that terminated or timed out hold the first observation of their new
// episode; reward, flags and episode statistics describe the step that
// ended the old one.
//
// Not thread-safe: call from one thread.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "heft/common/thread_pool.h"
#include "heft/sim/tracking_env.h"

namespace heft {

class VectorEnv {
 public:
  // `config` must have defaults applied (see LoadEnvConfig). Throws
  // heft::Error on a config/motion mismatch.
  VectorEnv(const config::EnvConfig& config, std::shared_ptr<const RobotModel> robot,
            std::shared_ptr<const MotionSet> motions, std::shared_ptr<const WindowCaps> caps = nullptr);
  ~VectorEnv();

  int num_envs() const { return static_cast<int>(envs_.size()); }
  int num_joints() const { return nq_; }
  int num_threads() const { return pool_.num_threads(); }
  const EnvObsLayouts& layouts() const { return shared_->layouts; }
  const EnvShared& shared() const { return *shared_; }

  // Resets every env (reference-state initialization).
  void Reset();
  // Resets env i to `motion` at `start_frame` and writes its observation row
  // (evaluation, labeling). Flags and reward of the row are cleared.
  void ResetEnv(int i, int motion, int start_frame);

  // Swaps the motion set the envs track, keeping their MuJoCo models, data
  // and buffers (a labeler worker moves from clip to clip without building
  // an env per clip). Every env must then be reset (Reset, or ResetEnv for
  // each env stepped) before it is stepped again. The failure-weighted clip
  // sampler starts over. Throws heft::Error as the constructor does on
  // motions that do not fit the robot or control rate; the envs keep the
  // old set then.
  void ReplaceMotions(std::shared_ptr<const MotionSet> motions);

  // Steps all envs with actions [num_envs][num_joints].
  void Step(const float* actions) { Step(actions, nullptr); }
  // Steps only envs with active[i] != 0 (all when `active` is null): rows of
  // the others keep their observations, and their reward and flags read 0.
  // Labeling uses it to stop simulating rollouts that have ended.
  void Step(const float* actions, const uint8_t* active);

  // WPC training progress p in [0, 1].
  void SetProgress(double progress);

  // On by default. Off: an env that terminates or times out is not reset;
  // its state, frame and observation row stay those of the step that ended
  // the episode (evaluation reads the last frame), and the caller must
  // ResetEnv it before stepping it again.
  void set_auto_reset(bool on) { auto_reset_ = on; }
  bool auto_reset() const { return auto_reset_; }

  const float* student_obs() const { return student_.data(); }
  const float* teacher_obs() const { return teacher_.data(); }
  const float* privileged_obs() const { return privileged_.data(); }
  const float* critic_obs() const { return critic_.data(); }
  const float* rewards() const { return reward_.data(); }
  // [num_envs][kNumRewardTerms], weighted.
  const float* reward_terms() const { return reward_terms_.data(); }
  const uint8_t* terminated() const { return terminated_.data(); }
  const uint8_t* truncated() const { return truncated_.data(); }
  // For envs whose episode ended in the last Step(): the critic observation
  // of the state the episode ended in (before the reset), so a learner can
  // bootstrap V(s_T) on time-outs. Rows of other envs are stale.
  const float* final_critic_obs() const { return final_critic_.data(); }
  // For envs whose episode ended in the last Step(): its return and length.
  const std::vector<double>& finished_return() const { return finished_return_; }
  const std::vector<int>& finished_length() const { return finished_length_; }
  // For envs whose episode ended in the last Step(): why (a TerminationCause;
  // kNone for a time-out).
  const std::vector<uint8_t>& finished_cause() const { return finished_cause_; }

  TrackingEnv& env(int i) { return *envs_[i]; }
  const TrackingEnv& env(int i) const { return *envs_[i]; }
  const ClipSampler& clip_sampler() const { return sampler_; }

 private:
  EnvOutputs Outputs(int i);

  std::shared_ptr<EnvShared> shared_;
  int nq_ = 0;
  std::vector<std::unique_ptr<TrackingEnv>> envs_;
  ThreadPool pool_;
  ClipSampler sampler_;
  // 1 for envs not reset since ReplaceMotions (stepping one is a bug).
  std::vector<uint8_t> stale_;
  std::vector<float> student_, teacher_, privileged_, critic_, final_critic_, reward_, reward_terms_;
  std::vector<uint8_t> terminated_, truncated_;
  std::vector<double> finished_return_;
  std::vector<int> finished_length_;
  std::vector<uint8_t> finished_cause_;
  bool auto_reset_ = true;
};

}  // namespace heft

// PPO with the RMA teacher-adapter-student structure (Sec. "Deployable
// Controller Training"; Table "Network architecture"), in the rsl_rl
// manner: Act -> Record (per env step) -> Update (per rollout).
//
//   teacher actor  pi_T([o_teacher, z]),   z     = E_p(o_privileged)
//   student actor  pi_S([o_student, z_hat]), z_hat = E_a(o_student)
//   critic         V(o_critic)
//
// Phases: TEACHER trains pi_T, E_p and V with PPO; ADAPTER rolls out the
// teacher (or the student: ppo.adapter_rollout STUDENT_ACTS, DAgger) and
// trains E_a with L_adapt = ||z_hat - z||^2 (weight 0.2) while cloning
// pi_T's mean actions into pi_S; STUDENT fine-tunes pi_S and V with
// PPO while rolling out z_hat (E_a keeps its L_adapt term). With no
// privileged observation (dims.privileged_obs = 0) there is no latent and
// the learner is plain PPO (used by the learning test).
//
// Torch stays behind this header (pimpl). Not thread-safe.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "heft/rl/checkpoint.h"
#include "heft/train.pb.h"

namespace heft {

struct LearnerDims {
  int teacher_obs = 0;
  int student_obs = 0;     // 0: no student / adapter
  int privileged_obs = 0;  // 0: no encoder, no latent
  int critic_obs = 0;
  int actions = 0;
  // Privileged columns the encoder sees as 0 after normalization (their
  // running mean); the critic still reads them (observation.
  // encoder_hidden_blocks). Empty: the encoder sees every column.
  std::vector<int> encoder_hidden_inputs;
};

// Row-major [num_envs][dim] inputs of one step; unused groups may be null.
struct ObsBatch {
  const float* teacher = nullptr;
  const float* student = nullptr;
  const float* privileged = nullptr;
  const float* critic = nullptr;
};

// One rollout worker's block of `steps` x `envs` transitions (distributed
// mode), raw observations [steps][envs][dim]. Unused groups may be null.
struct RolloutSegment {
  int steps = 0, envs = 0;
  const float* teacher = nullptr;
  const float* student = nullptr;
  const float* privileged = nullptr;
  const float* critic = nullptr;
  const float* actions = nullptr;      // [steps][envs][actions]
  const float* log_prob = nullptr;     // [steps][envs]
  const float* rewards = nullptr;      // [steps][envs], unscaled
  const uint8_t* terminated = nullptr;
  const uint8_t* truncated = nullptr;
  // Time-outs: flat index t * envs + i and the final critic observation of each.
  const int32_t* final_index = nullptr;
  int num_final = 0;
  const float* final_critic = nullptr;  // [num_final][critic]
  const float* last_critic = nullptr;   // [envs][critic], after the last step
  // TEACHER phase: instead of `student` rows, their per-column sum and sum
  // of squares (float64, [student_obs]) for the student normalizer.
  const double* student_sum = nullptr;
  const double* student_sum_sq = nullptr;
};

// Means over the update's minibatches.
struct UpdateStats {
  double surrogate_loss = 0, value_loss = 0, entropy = 0, adapter_loss = 0, imitation_loss = 0;
  double kl = 0, clip_fraction = 0, learning_rate = 0, action_std = 0;
  long long samples = 0;
};

class RmaLearner {
 public:
  // Builds the networks (sizes from `network`; empty lists get the CPU
  // defaults of train.proto) and seeds torch. Throws heft::Error on bad
  // sizes or an init_noise_std list whose length is neither 1 nor actions.
  RmaLearner(const config::NetworkConfig& network, const config::PpoConfig& ppo, const LearnerDims& dims,
             int num_envs, uint64_t seed, int torch_threads);
  ~RmaLearner();

  void SetPhase(config::TrainConfig::Phase phase);
  // Back to ppo.learning_rate (a phase starts from its own rate, not the
  // previous phase's adapted one).
  void ResetLearningRate();
  double learning_rate() const;
  // The rollout's rewards as recorded (scaled, time-outs bootstrapped).
  std::vector<float> RecordedRewardsForTesting() const;
  // The advantage weights pi_prox / pi_behaviour the last UpdateFromSegments
  // used (decoupled_off_policy; empty otherwise), time-major.
  std::vector<float> OffPolicyWeightsForTesting() const;
  config::TrainConfig::Phase phase() const;
  // True when the student actor acts (Act, Sample): STUDENT, or ADAPTER with
  // ppo.adapter_rollout STUDENT_ACTS; else the teacher.
  bool acting_student() const;
  const LearnerDims& dims() const;

  // Samples actions [num_envs][actions] from the phase's acting policy
  // (teacher in TEACHER; in ADAPTER the teacher, or the student with
  // ppo.adapter_rollout STUDENT_ACTS; student in STUDENT) and records the step's
  // inputs and log-probabilities. Updates the observation normalizers. The
  // rollout's values V(s_t) are computed in Update, in one batch over the
  // stored (already normalized) critic inputs: the critic does not change
  // during a rollout, so they are the values at acting time.
  void Act(const ObsBatch& obs, float* actions);
  // The rewards and flags of the step Act() chose. Time-outs bootstrap:
  // r += gamma * V(final_critic_obs) on truncated rows.
  void Record(const float* rewards, const uint8_t* terminated, const uint8_t* truncated, const float* final_critic_obs);
  // True once rollout_length steps are recorded.
  bool RolloutFull() const;
  // GAE from V(last_obs.critic), then epochs x minibatches of the phase's
  // loss; clears the rollout.
  UpdateStats Update(const ObsBatch& last_obs);

  // ---- Distributed mode (heft/cluster) ----
  // Rollout worker: samples `rows` actions from the phase's acting policy
  // with the current normalizers, which stay frozen (no recording, no
  // statistics update: a worker acts exactly as the parameter version it
  // holds). Outputs [rows][actions] and [rows]; any output may be null.
  void Sample(const ObsBatch& obs, int rows, float* actions, float* log_prob, float* values);

  // Learner: writes a worker's segment into env columns [column, column +
  // envs) of the rollout storage (steps must equal rollout_length). Inputs
  // are normalized with the current statistics (those the worker acted
  // with when its version is current); the segment's statistics are merged
  // into the normalizers after the next update, so every chunk of one
  // batch sees the same normalization. Values are recomputed with the
  // current critic (correcting chunks of older versions), time-outs are
  // bootstrapped with it. Throws heft::Error on a shape mismatch.
  void AddSegment(int column, const RolloutSegment& segment);
  // Columns filled by AddSegment since the last update.
  int segment_columns() const;
  // PPO / adapter update over the stored segments (all num_envs columns
  // must be filled), then merges the batch's observation statistics.
  UpdateStats UpdateFromSegments();

  // Mean actions, no sampling, no recording (evaluation).
  void ActDeterministic(const ObsBatch& obs, bool student, float* actions);

  // Parameters, normalizer statistics, log-std and learning rate as named
  // host tensors (checkpoints) and back; with_optimizer_state adds Adam's
  // moments and step counts ("optimizer.*", for the current phase: a
  // training checkpoint). ImportTensors throws heft::Error naming `source`
  // and the tensor on a missing tensor or shape mismatch. With
  // with_optimizer_state (a learner resuming) it also restores a stored
  // optimizer state made for the phase the learner is in (SetPhase first; a
  // later SetPhase to the same phase keeps it); otherwise, or without one,
  // the moments start from zero: optimizer_state_restored() says which.
  std::map<std::string, HostTensor> ExportTensors(bool with_optimizer_state = false) const;
  void ImportTensors(const std::map<std::string, HostTensor>& tensors, const std::string& source,
                     bool with_optimizer_state = false);
  bool optimizer_state_restored() const;

  // The deployable subset: student normalizer, adapter, student actor.
  std::map<std::string, HostTensor> ExportDeployable() const;

  // Testing hook: PPO's clipped surrogate loss for given log-probs and
  // advantages, -mean(min(r A, clip(r, 1-e, 1+e) A)) with r = exp(lp - old).
  static double ClippedSurrogate(const std::vector<float>& log_prob, const std::vector<float>& old_log_prob,
                                 const std::vector<float>& advantages, double clip);
  // Testing hook: L_adapt = mean over rows of ||z_hat - z||^2.
  static double AdapterLoss(const std::vector<float>& z_hat, const std::vector<float>& z, int latent_dim);

 private:
  UpdateStats UpdateWithLastValues(const std::vector<float>& last_values);

  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace heft

// One rollout of `steps` x `envs` transitions in host arrays, in the form
// RmaLearner::AddSegment() takes. The embedded trainer's overlapped mode
// (TrainConfig.overlap_rollout_with_update) collects the next rollout into
// one of these on a second thread while the learner updates on the last:
// the same path the cluster's workers and learner take, without the wire.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "heft/rl/rma_learner.h"

namespace heft {

// Adds `n` rows of `dim` floats, row-major, to per-column float64 sums and
// sums of squares (a batch's observation statistics without keeping its
// rows; the cluster's chunk builder uses it too).
void AddColumnSums(const float* rows, size_t n, int dim, double* sum, double* sum_sq);

class RolloutBuffer {
 public:
  RolloutBuffer(const LearnerDims& dims, int steps, int envs);

  // Starts a rollout (call before the first RecordInputs; the student rows
  // are allocated here, and only when kept). `student_stats_only`: keep the student observation's
  // column sums instead of its rows (the TEACHER phase needs only its
  // statistics).
  void Begin(bool student_stats_only);
  // Step t's raw observations [envs][dim] before the step. The policy's
  // outputs for them go to actions(t) and log_prob(t).
  void RecordInputs(int t, const ObsBatch& obs);
  float* actions(int t) { return &actions_[Row(t) * dims_.actions]; }
  float* log_prob(int t) { return &log_prob_[Row(t)]; }
  // Step t's results; final_critic rows are read for envs whose episode
  // timed out (truncated and not terminated).
  void RecordResults(int t, const float* rewards, const uint8_t* terminated, const uint8_t* truncated,
                     const float* final_critic);
  // The critic observation after the last step.
  void RecordLast(const float* critic);

  // Points into this buffer (valid until the next Begin()).
  RolloutSegment segment() const;

  int steps() const { return steps_; }
  int envs() const { return envs_; }

 private:
  size_t Row(int t) const { return static_cast<size_t>(t) * envs_; }

  LearnerDims dims_;
  int steps_, envs_;
  bool student_stats_only_ = false;
  std::vector<float> teacher_, student_, privileged_, critic_, actions_, log_prob_, rewards_;
  std::vector<uint8_t> terminated_, truncated_;
  std::vector<int32_t> final_index_;
  std::vector<float> final_critic_, last_critic_;
  std::vector<double> student_sum_, student_sum_sq_;
};

}  // namespace heft

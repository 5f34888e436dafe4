#include "heft/rl/rollout_buffer.h"

#include <cstring>

#include "heft/common/error.h"

namespace heft {

void AddColumnSums(const float* rows, size_t n, int dim, double* sum, double* sum_sq) {
  for (size_t i = 0; i < n; ++i) {
    const float* row = rows + i * dim;
    for (int j = 0; j < dim; ++j) {
      const double x = row[j];
      sum[j] += x;
      sum_sq[j] += x * x;
    }
  }
}

RolloutBuffer::RolloutBuffer(const LearnerDims& dims, int steps, int envs) : dims_(dims), steps_(steps), envs_(envs) {
  HEFT_CHECK(steps > 0 && envs > 0, "rollout buffer of {} steps x {} envs", steps, envs);
  const size_t rows = static_cast<size_t>(steps) * envs;
  teacher_.resize(rows * dims.teacher_obs);
  privileged_.resize(rows * dims.privileged_obs);
  critic_.resize(rows * dims.critic_obs);
  actions_.resize(rows * dims.actions);
  log_prob_.resize(rows);
  rewards_.resize(rows);
  terminated_.resize(rows);
  truncated_.resize(rows);
  last_critic_.resize(static_cast<size_t>(envs) * dims.critic_obs);
}

void RolloutBuffer::Begin(bool student_stats_only) {
  student_stats_only_ = student_stats_only && dims_.student_obs > 0;
  const size_t rows = static_cast<size_t>(steps_) * envs_;
  if (student_stats_only_) {
    std::vector<float>().swap(student_);  // the rows are not kept: free them
    student_sum_.assign(dims_.student_obs, 0.0);
    student_sum_sq_.assign(dims_.student_obs, 0.0);
  } else {
    student_.resize(rows * dims_.student_obs);
    student_sum_.clear();
    student_sum_sq_.clear();
  }
  final_index_.clear();
  final_critic_.clear();
}

void RolloutBuffer::RecordInputs(int t, const ObsBatch& obs) {
  HEFT_CHECK(t >= 0 && t < steps_, "rollout step {} of {}", t, steps_);
  const size_t n = envs_, r0 = Row(t);
  auto copy = [&](std::vector<float>& to, const float* from, int dim) {
    if (dim > 0) std::memcpy(&to[r0 * dim], from, n * dim * sizeof(float));
  };
  copy(teacher_, obs.teacher, dims_.teacher_obs);
  copy(privileged_, obs.privileged, dims_.privileged_obs);
  copy(critic_, obs.critic, dims_.critic_obs);
  if (dims_.student_obs <= 0) return;
  if (!student_stats_only_) {
    copy(student_, obs.student, dims_.student_obs);
    return;
  }
  AddColumnSums(obs.student, n, dims_.student_obs, student_sum_.data(), student_sum_sq_.data());
}

void RolloutBuffer::RecordResults(int t, const float* rewards, const uint8_t* terminated, const uint8_t* truncated,
                                  const float* final_critic) {
  HEFT_CHECK(t >= 0 && t < steps_, "rollout step {} of {}", t, steps_);
  const size_t r0 = Row(t), dc = dims_.critic_obs;
  std::memcpy(&rewards_[r0], rewards, envs_ * sizeof(float));
  std::memcpy(&terminated_[r0], terminated, envs_);
  std::memcpy(&truncated_[r0], truncated, envs_);
  for (int i = 0; i < envs_; ++i) {
    if (!truncated[i] || terminated[i]) continue;
    HEFT_CHECK(final_critic != nullptr, "a time-out at step {} and no final critic observation", t);
    final_index_.push_back(static_cast<int32_t>(r0 + i));
    const float* row = final_critic + static_cast<size_t>(i) * dc;
    final_critic_.insert(final_critic_.end(), row, row + dc);
  }
}

void RolloutBuffer::RecordLast(const float* critic) {
  std::memcpy(last_critic_.data(), critic, last_critic_.size() * sizeof(float));
}

RolloutSegment RolloutBuffer::segment() const {
  RolloutSegment s;
  s.steps = steps_;
  s.envs = envs_;
  s.teacher = teacher_.data();
  s.privileged = dims_.privileged_obs > 0 ? privileged_.data() : nullptr;
  s.critic = critic_.data();
  s.actions = actions_.data();
  s.log_prob = log_prob_.data();
  s.rewards = rewards_.data();
  s.terminated = terminated_.data();
  s.truncated = truncated_.data();
  s.final_index = final_index_.data();
  s.num_final = static_cast<int>(final_index_.size());
  s.final_critic = final_critic_.data();
  s.last_critic = last_critic_.data();
  if (dims_.student_obs > 0) {
    if (student_stats_only_) {
      s.student_sum = student_sum_.data();
      s.student_sum_sq = student_sum_sq_.data();
    } else {
      s.student = student_.data();
    }
  }
  return s;
}

}  // namespace heft

#include "heft/sim/vector_env.h"

#include <algorithm>

#include "heft/common/error.h"

namespace heft {

VectorEnv::VectorEnv(const config::EnvConfig& config, std::shared_ptr<const RobotModel> robot,
                     std::shared_ptr<const MotionSet> motions, std::shared_ptr<const WindowCaps> caps)
    : shared_(EnvShared::Create(config, robot, motions, std::move(caps))),
      nq_(robot->num_joints()),
      pool_(config.num_threads()),
      sampler_(config.reset(), static_cast<int>(motions->size())) {
  const int n = config.num_envs();
  envs_.reserve(n);
  for (int i = 0; i < n; ++i) envs_.push_back(std::make_unique<TrackingEnv>(shared_, static_cast<uint64_t>(i)));
  const auto& l = shared_->layouts;
  student_.assign(static_cast<size_t>(n) * l.student.dim(), 0.0f);
  teacher_.assign(static_cast<size_t>(n) * l.teacher.dim(), 0.0f);
  privileged_.assign(static_cast<size_t>(n) * l.privileged.dim(), 0.0f);
  critic_.assign(static_cast<size_t>(n) * l.critic.dim(), 0.0f);
  final_critic_.assign(static_cast<size_t>(n) * l.critic.dim(), 0.0f);
  reward_.assign(n, 0.0f);
  reward_terms_.assign(static_cast<size_t>(n) * kNumRewardTerms, 0.0f);
  terminated_.assign(n, 0);
  truncated_.assign(n, 0);
  finished_return_.assign(n, 0.0);
  finished_length_.assign(n, 0);
  finished_cause_.assign(n, 0);
  stale_.assign(n, 0);
}

void VectorEnv::ReplaceMotions(std::shared_ptr<const MotionSet> motions) {
  HEFT_CHECK(motions != nullptr);
  EnvShared::CheckMotions(*motions, *shared_->robot, shared_->config.control_dt());
  sampler_ = ClipSampler(shared_->config.reset(), static_cast<int>(motions->size()));
  shared_->motions = std::move(motions);
  std::fill(stale_.begin(), stale_.end(), 1);
}

VectorEnv::~VectorEnv() = default;

EnvOutputs VectorEnv::Outputs(int i) {
  const auto& l = shared_->layouts;
  const size_t row = static_cast<size_t>(i);
  EnvOutputs o;
  o.student_obs = student_.data() + row * l.student.dim();
  o.teacher_obs = teacher_.data() + row * l.teacher.dim();
  o.privileged_obs = privileged_.data() + row * l.privileged.dim();
  o.critic_obs = critic_.data() + row * l.critic.dim();
  o.reward = reward_.data() + row;
  o.reward_terms = reward_terms_.data() + row * kNumRewardTerms;
  o.terminated = terminated_.data() + row;
  o.truncated = truncated_.data() + row;
  return o;
}

void VectorEnv::Reset() {
  pool_.ParallelFor(envs_.size(), [&](size_t begin, size_t end, int) {
    for (size_t i = begin; i < end; ++i) envs_[i]->ResetSampled(sampler_, Outputs(static_cast<int>(i)));
  });
  std::fill(stale_.begin(), stale_.end(), 0);
}

void VectorEnv::ResetEnv(int i, int motion, int start_frame) {
  HEFT_CHECK(i >= 0 && i < num_envs());
  envs_[i]->Reset(motion, start_frame, Outputs(i));
  stale_[i] = 0;
}

void VectorEnv::SetProgress(double progress) { shared_->progress = progress < 0 ? 0 : (progress > 1 ? 1 : progress); }

void VectorEnv::Step(const float* actions, const uint8_t* active) {
  for (int i = 0; i < num_envs(); ++i) {
    if (stale_[i] && !(active && !active[i])) {
      ThrowError("env {}: stepped after ReplaceMotions without a reset (Reset or ResetEnv it first)", i);
    }
  }
  // Phase 1: step every (active) env (parallel).
  pool_.ParallelFor(envs_.size(), [&](size_t begin, size_t end, int) {
    for (size_t i = begin; i < end; ++i) {
      if (active && !active[i]) {
        reward_[i] = 0.0f;
        std::fill_n(reward_terms_.begin() + i * kNumRewardTerms, kNumRewardTerms, 0.0f);
        terminated_[i] = truncated_[i] = 0;
        continue;
      }
      envs_[i]->Step(actions + i * nq_, Outputs(static_cast<int>(i)));
    }
  });
  // Phase 2: record finished episodes in env order (serial, deterministic).
  bool any_done = false;
  for (size_t i = 0; i < envs_.size(); ++i) {
    const TrackingEnv& e = *envs_[i];
    if (active && !active[i]) continue;
    if (e.terminated() || e.truncated()) {
      any_done = true;
      finished_return_[i] = e.episode_return();
      finished_length_[i] = e.episode_step();
      finished_cause_[i] = static_cast<uint8_t>(e.termination_cause());
      sampler_.Record(e.motion(), e.terminated());
    }
  }
  if (!any_done || !auto_reset_) return;
  sampler_.Rebuild();
  // Phase 3: reset finished envs (parallel). Their reward/flags stay as the
  // step wrote them; only observations are replaced.
  pool_.ParallelFor(envs_.size(), [&](size_t begin, size_t end, int) {
    for (size_t i = begin; i < end; ++i) {
      if (!terminated_[i] && !truncated_[i]) continue;
      EnvOutputs o = Outputs(static_cast<int>(i));
      const size_t dim = shared_->layouts.critic.dim();
      std::copy(o.critic_obs, o.critic_obs + dim, final_critic_.begin() + i * dim);
      o.reward = nullptr;
      o.reward_terms = nullptr;
      o.terminated = nullptr;
      o.truncated = nullptr;
      envs_[i]->ResetSampled(sampler_, o);
    }
  });
}

}  // namespace heft

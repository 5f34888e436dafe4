// PPO must learn: a MuJoCo cart-pole (inline MJCF) balanced from small
// random starts. Reward 1 per step while |theta| < 0.5 rad and |x| < 2.4 m;
// episodes time out after 250 control steps (5 s at 50 Hz). A random policy
// survives ~20 steps. The test passes when the mean return of the episodes
// of the last 32 finished episodes reaches 200 within the iteration budget
// (seconds on one core). Checked by hand: flipping the advantage sign fails
// it (best mean return 28.8), and so does inverting the clip's pessimism
// (max instead of min: best 69.5). Removing the clip entirely still learns
// this easy task; the hand-computed surrogate test (ppo_math_test.cc)
// catches that. The same budget holds for rollouts collected one parameter
// version behind (the trainer's overlap_rollout_with_update). When written,
// the two crossed at iterations 24 and 18 of the 150.
#include <algorithm>
#include <cmath>
#include <deque>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include "heft/common/rng.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/rollout_buffer.h"
#include "heft/robot/robot_model.h"

namespace heft {
namespace {

constexpr char kCartPole[] = R"(
<mujoco model="cartpole">
  <option timestep="0.01"/>
  <worldbody>
    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0" limited="true" range="-3 3" damping="0.1"/>
      <geom type="box" size="0.2 0.1 0.05" mass="1"/>
      <body name="pole">
        <joint name="hinge" type="hinge" axis="0 1 0" damping="0.01"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.6" size="0.03" mass="0.1"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="slider" gear="10" ctrllimited="true" ctrlrange="-1 1"/></actuator>
</mujoco>)";

class CartPoleEnvs {
 public:
  CartPoleEnvs(int n, uint64_t seed) : n_(n), rng_(seed, 0) {
    model_ = CompileMjcfStringOrThrow(kCartPole, "cartpole");
    for (int i = 0; i < n; ++i) {
      datas_.push_back(mj_makeData(model_));
      Reset(i);
    }
    obs_.assign(static_cast<size_t>(n) * 5, 0.0f);
    rewards_.assign(n, 0.0f);
    terminated_.assign(n, 0);
    truncated_.assign(n, 0);
    final_obs_.assign(static_cast<size_t>(n) * 5, 0.0f);
    for (int i = 0; i < n; ++i) WriteObs(i, obs_.data());
  }
  ~CartPoleEnvs() {
    for (auto* d : datas_) mj_deleteData(d);
    mj_deleteModel(model_);
  }

  void Step(const float* actions) {
    finished_returns_.clear();
    for (int i = 0; i < n_; ++i) {
      mjData* d = datas_[i];
      d->ctrl[0] = std::max(-1.0f, std::min(1.0f, actions[i]));
      for (int s = 0; s < 2; ++s) mj_step(model_, d);
      ++steps_[i];
      const bool fell = std::abs(d->qpos[1]) > 0.5 || std::abs(d->qpos[0]) > 2.4;
      rewards_[i] = fell ? 0.0f : 1.0f;
      returns_[i] += rewards_[i];
      terminated_[i] = fell;
      truncated_[i] = !fell && steps_[i] >= 250;
      if (terminated_[i] || truncated_[i]) {
        WriteObs(i, final_obs_.data());
        finished_returns_.push_back(returns_[i]);
        Reset(i);
      }
      WriteObs(i, obs_.data());
    }
  }

  const float* obs() const { return obs_.data(); }
  const float* rewards() const { return rewards_.data(); }
  const uint8_t* terminated() const { return terminated_.data(); }
  const uint8_t* truncated() const { return truncated_.data(); }
  const float* final_obs() const { return final_obs_.data(); }
  const std::vector<double>& finished_returns() const { return finished_returns_; }

 private:
  void Reset(int i) {
    mjData* d = datas_[i];
    mj_resetData(model_, d);
    d->qpos[0] = rng_.Uniform(-0.2, 0.2);
    d->qpos[1] = rng_.Uniform(-0.1, 0.1);
    d->qvel[0] = rng_.Uniform(-0.1, 0.1);
    d->qvel[1] = rng_.Uniform(-0.1, 0.1);
    mj_forward(model_, d);
    if (steps_.size() < static_cast<size_t>(n_)) {
      steps_.assign(n_, 0);
      returns_.assign(n_, 0.0);
    }
    steps_[i] = 0;
    returns_[i] = 0.0;
  }
  void WriteObs(int i, float* out) const {
    const mjData* d = datas_[i];
    float* o = out + 5 * i;
    o[0] = static_cast<float>(d->qpos[0]);
    o[1] = static_cast<float>(std::cos(d->qpos[1]));
    o[2] = static_cast<float>(std::sin(d->qpos[1]));
    o[3] = static_cast<float>(d->qvel[0]);
    o[4] = static_cast<float>(d->qvel[1]);
  }

  int n_;
  Rng rng_;
  mjModel* model_ = nullptr;
  std::vector<mjData*> datas_;
  std::vector<int> steps_;
  std::vector<double> returns_, finished_returns_;
  std::vector<float> obs_, rewards_, final_obs_;
  std::vector<uint8_t> terminated_, truncated_;
};

enum class Collection {
  // Act -> Record -> Update with the learner's own policy (the paper's PPO).
  kSynchronous,
  // The embedded trainer's overlapped mode: each rollout is collected by an
  // acting copy holding the parameters from before the last update (one
  // version behind) into a RolloutBuffer, and trained on through
  // AddSegment / UpdateFromSegments. Here the two run in turn; the trainer
  // runs them on two threads, with the same arithmetic.
  kOneVersionBehind,
  // The same, with PpoConfig.decoupled_off_policy (the ratio clipped around
  // the pre-update policy, advantages weighted by pi_prox / pi_behaviour).
  kOneVersionBehindDecoupled,
};

// Iterations until the mean return of the last 32 finished episodes reaches
// 200, or -1 within the budget.
int IterationsToBalance(Collection mode) {
  constexpr int kEnvs = 32, kMaxIterations = 150, kSteps = 32;
  constexpr double kThreshold = 200.0;
  config::NetworkConfig net;
  for (int h : {64, 64}) {
    net.add_actor_hidden(h);
    net.add_critic_hidden(h);
  }
  net.add_init_noise_std(0.5);
  config::PpoConfig ppo;
  ppo.set_rollout_length(kSteps);
  // A fixed learning rate and many epochs per rollout: the trust region
  // comes from the ratio clip alone (an adaptive KL schedule would mask a
  // broken clip).
  ppo.set_schedule(config::PpoConfig::FIXED);
  ppo.set_epochs(10);
  ppo.set_minibatches(4);
  ppo.set_learning_rate(1e-3);
  ppo.set_entropy_coef(0.0);
  ppo.set_decoupled_off_policy(mode == Collection::kOneVersionBehindDecoupled);
  LearnerDims dims;
  dims.teacher_obs = 5;
  dims.critic_obs = 5;
  dims.actions = 1;
  RmaLearner learner(net, ppo, dims, kEnvs, /*seed=*/3, /*torch_threads=*/1);
  RmaLearner actor(net, ppo, dims, kEnvs, /*seed=*/4, /*torch_threads=*/1);
  RolloutBuffer ready(dims, kSteps, kEnvs), next(dims, kSteps, kEnvs);
  CartPoleEnvs envs(kEnvs, 11);
  std::vector<float> actions(kEnvs);
  // The mean return of the last 32 finished episodes.
  std::deque<double> recent;
  int count = 0;
  auto count_finished = [&] {
    for (double r : envs.finished_returns()) {
      recent.push_back(r);
      if (recent.size() > 32) recent.pop_front();
      ++count;
    }
  };
  auto collect = [&](RolloutBuffer& buffer) {
    buffer.Begin(false);
    for (int t = 0; t < kSteps; ++t) {
      const ObsBatch obs{envs.obs(), nullptr, nullptr, envs.obs()};
      buffer.RecordInputs(t, obs);
      actor.Sample(obs, kEnvs, buffer.actions(t), buffer.log_prob(t), nullptr);
      envs.Step(buffer.actions(t));
      buffer.RecordResults(t, envs.rewards(), envs.terminated(), envs.truncated(), envs.final_obs());
      count_finished();
    }
    buffer.RecordLast(envs.obs());
  };
  if (mode != Collection::kSynchronous) {
    actor.ImportTensors(learner.ExportTensors(), "learner");
    collect(ready);
  }
  double best = 0, last_mean = 0;
  for (int it = 0; it < kMaxIterations; ++it) {
    count = 0;
    if (mode == Collection::kSynchronous) {
      while (!learner.RolloutFull()) {
        learner.Act(ObsBatch{envs.obs(), nullptr, nullptr, envs.obs()}, actions.data());
        envs.Step(actions.data());
        learner.Record(envs.rewards(), envs.terminated(), envs.truncated(), envs.final_obs());
        count_finished();
      }
      learner.Update(ObsBatch{envs.obs(), nullptr, nullptr, envs.obs()});
    } else {
      learner.AddSegment(0, ready.segment());
      actor.ImportTensors(learner.ExportTensors(), "learner");
      collect(next);  // acts with the parameters before this update
      learner.UpdateFromSegments();
      std::swap(ready, next);
    }
    if (recent.size() == 32) {
      last_mean = 0;
      for (double r : recent) last_mean += r / 32.0;
      best = std::max(best, last_mean);
      if (last_mean >= kThreshold) {
        std::printf("crossed %.0f at iteration %d\n", kThreshold, it);
        return it;
      }
    }
    if (it % 10 == 0) {
      std::printf("iteration %3d: mean return of the last 32 episodes %.1f (%d finished now)\n", it, last_mean, count);
    }
  }
  std::printf("did not reach %.0f in %d iterations (best mean return %.1f)\n", kThreshold, kMaxIterations, best);
  return -1;
}

TEST(PpoLearning, CartPoleReturnCrossesTwoHundredWithinTheBudget) {
  EXPECT_GE(IterationsToBalance(Collection::kSynchronous), 0) << "synchronous PPO did not balance the cart-pole";
}

TEST(PpoLearning, CartPoleAlsoLearnsWithRolloutsOneVersionBehind) {
  EXPECT_GE(IterationsToBalance(Collection::kOneVersionBehind), 0)
      << "PPO on rollouts one parameter version behind did not balance the cart-pole";
}

TEST(PpoLearning, CartPoleLearnsWithDecoupledOffPolicyCorrection) {
  EXPECT_GE(IterationsToBalance(Collection::kOneVersionBehindDecoupled), 0)
      << "decoupled PPO on rollouts one parameter version behind did not balance the cart-pole";
}

}  // namespace
}  // namespace heft

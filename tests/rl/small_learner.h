// A small student + adapter learner with non-trivial normalizer statistics
// (five batches of random observations seen), in the ADAPTER phase: what
// heft export receives, at test size (student 30 inputs, latent 16, 29
// actions).
#pragma once

#include <memory>
#include <vector>

#include "heft/common/rng.h"
#include "heft/rl/rma_learner.h"

namespace heft::testing {

struct SmallLearner {
  LearnerDims dims;
  config::NetworkConfig net;
  std::unique_ptr<RmaLearner> learner;
};

inline SmallLearner MakeSmallLearner(int num_envs = 4) {
  SmallLearner s;
  s.dims.teacher_obs = 40;
  s.dims.student_obs = 30;
  s.dims.privileged_obs = 20;
  s.dims.critic_obs = 50;
  s.dims.actions = 29;
  for (int h : {64, 64, 32}) s.net.add_actor_hidden(h);
  s.net.add_critic_hidden(32);
  s.net.add_encoder_hidden(32);
  s.net.set_latent_dim(16);
  for (int h : {48, 32}) s.net.add_adapter_hidden(h);
  const int n = num_envs;
  s.learner = std::make_unique<RmaLearner>(s.net, config::PpoConfig(), s.dims, n, 5, 1);
  Rng rng(3, 0);
  std::vector<float> t(n * 40), st(n * 30), p(n * 20), c(n * 50), a(n * 29);
  auto fill = [&](std::vector<float>& v, double scale) {
    for (auto& x : v) x = static_cast<float>(rng.Uniform(-scale, scale));
  };
  for (int k = 0; k < 5; ++k) {
    fill(t, 2);
    fill(st, 3);
    fill(p, 1);
    fill(c, 2);
    s.learner->Act(ObsBatch{t.data(), st.data(), p.data(), c.data()}, a.data());
  }
  s.learner->SetPhase(config::TrainConfig::ADAPTER);
  return s;
}

}  // namespace heft::testing

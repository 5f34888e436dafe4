// Measures PPO update throughput against a raw libtorch loop over the same
// networks and minibatches (`heft bench learner`).
#pragma once

#include "heft/rl/rma_learner.h"

namespace heft {

struct LearnerBenchmark {
  double learner_samples_per_s = 0;  // RmaLearner::Update: samples x epochs / s
  double raw_samples_per_s = 0;      // forward + backward + Adam, same nets
  long long batch = 0;               // samples per rollout
  int minibatch = 0;
};

// Runs both for about `seconds` each (alternating rounds, medians).
LearnerBenchmark BenchmarkLearner(const config::NetworkConfig& network, const config::PpoConfig& ppo,
                                  const LearnerDims& dims, int num_envs, int torch_threads, double seconds);

}  // namespace heft

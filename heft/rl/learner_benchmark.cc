#include "heft/rl/learner_benchmark.h"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <vector>

namespace heft {
namespace {

using Clock = std::chrono::steady_clock;

torch::nn::Sequential Mlp(int in, const std::vector<int>& hidden, int out) {
  torch::nn::Sequential seq;
  int prev = in;
  for (int h : hidden) {
    seq->push_back(torch::nn::Linear(prev, h));
    seq->push_back(torch::nn::ELU());
    prev = h;
  }
  seq->push_back(torch::nn::Linear(prev, out));
  return seq;
}

std::vector<int> Sizes(const google::protobuf::RepeatedField<int32_t>& v, std::vector<int> fallback) {
  return v.empty() ? fallback : std::vector<int>(v.begin(), v.end());
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

LearnerBenchmark BenchmarkLearner(const config::NetworkConfig& network, const config::PpoConfig& ppo,
                                  const LearnerDims& dims, int num_envs, int torch_threads, double seconds) {
  LearnerBenchmark out;
  at::set_num_threads(torch_threads);
  const int64_t t_len = ppo.rollout_length(), total = t_len * num_envs;
  const int64_t mb = std::max<int64_t>(1, total / ppo.minibatches());
  out.batch = total;
  out.minibatch = static_cast<int>(mb);

  // The learner, teacher phase: rollouts from random observations.
  RmaLearner learner(network, ppo, dims, num_envs, 1, torch_threads);
  std::vector<float> teacher(static_cast<size_t>(num_envs) * dims.teacher_obs),
      priv(static_cast<size_t>(num_envs) * std::max(1, dims.privileged_obs)),
      critic(static_cast<size_t>(num_envs) * dims.critic_obs), student(static_cast<size_t>(num_envs) * std::max(1, dims.student_obs)),
      actions(static_cast<size_t>(num_envs) * dims.actions), rewards(num_envs, 1.0f);
  std::vector<uint8_t> flags(num_envs, 0);
  for (auto* v : {&teacher, &priv, &critic, &student}) {
    for (size_t i = 0; i < v->size(); ++i) (*v)[i] = static_cast<float>((i * 2654435761u % 1000) / 1000.0 - 0.5);
  }
  const ObsBatch obs{teacher.data(), dims.student_obs ? student.data() : nullptr,
                     dims.privileged_obs ? priv.data() : nullptr, critic.data()};
  auto learner_round = [&] {
    while (!learner.RolloutFull()) {
      learner.Act(obs, actions.data());
      learner.Record(rewards.data(), flags.data(), flags.data(), nullptr);
    }
    const auto t0 = Clock::now();
    learner.Update(obs);
    return static_cast<double>(total * ppo.epochs()) / std::chrono::duration<double>(Clock::now() - t0).count();
  };

  // The raw loop: the same three networks (teacher actor on [obs, z],
  // encoder, critic), one minibatch: forward, a squared loss, backward,
  // clip, Adam, epochs x minibatches times.
  const int latent = dims.privileged_obs > 0 ? network.latent_dim() : 0;
  auto actor = Mlp(dims.teacher_obs + latent, Sizes(network.actor_hidden(), {256, 256, 128}), dims.actions);
  auto critic_net = Mlp(dims.critic_obs, Sizes(network.critic_hidden(), {256, 256, 128}), 1);
  torch::nn::Sequential encoder{nullptr};
  std::vector<torch::Tensor> params = actor->parameters();
  for (auto& p : critic_net->parameters()) params.push_back(p);
  if (latent > 0) {
    encoder = Mlp(dims.privileged_obs, Sizes(network.encoder_hidden(), {128}), latent);
    for (auto& p : encoder->parameters()) params.push_back(p);
  }
  torch::optim::Adam adam(params, torch::optim::AdamOptions(1e-4));
  const auto x_t = torch::randn({total, dims.teacher_obs});
  const auto x_c = torch::randn({total, dims.critic_obs});
  const auto x_p = latent > 0 ? torch::randn({total, dims.privileged_obs}) : torch::Tensor();
  const auto target_a = torch::randn({total, dims.actions});
  const auto target_v = torch::randn({total});
  auto raw_round = [&] {
    const auto t0 = Clock::now();
    for (int epoch = 0; epoch < ppo.epochs(); ++epoch) {
      const auto perm = torch::randperm(total, torch::kLong);
      for (int64_t s = 0; s + mb <= total; s += mb) {
        const auto idx = perm.slice(0, s, s + mb);
        auto in = x_t.index_select(0, idx);
        if (latent > 0) in = torch::cat({in, encoder->forward(x_p.index_select(0, idx))}, -1);
        const auto loss = (actor->forward(in) - target_a.index_select(0, idx)).pow(2).mean() +
                          (critic_net->forward(x_c.index_select(0, idx)).squeeze(-1) - target_v.index_select(0, idx))
                              .pow(2)
                              .mean();
        adam.zero_grad();
        loss.backward();
        torch::nn::utils::clip_grad_norm_(params, 1.0);
        adam.step();
      }
    }
    return static_cast<double>(total * ppo.epochs()) / std::chrono::duration<double>(Clock::now() - t0).count();
  };

  learner_round();  // warm-up
  raw_round();
  std::vector<double> learner_rates, raw_rates;
  const auto start = Clock::now();
  while (std::chrono::duration<double>(Clock::now() - start).count() < 2 * seconds || learner_rates.size() < 3) {
    learner_rates.push_back(learner_round());
    raw_rates.push_back(raw_round());
  }
  out.learner_samples_per_s = Median(learner_rates);
  out.raw_samples_per_s = Median(raw_rates);
  return out;
}

}  // namespace heft

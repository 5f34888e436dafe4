// A tiny G1 cluster config for the cluster tests: 4 envs per worker, 8-step
// chunks, small networks, 2 chunks per update. Seconds per iteration on 2
// cores, the real env, robot and learner.
#pragma once

#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "heft/cluster/cluster_config.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/rl/trainer.h"

namespace heft::testing {

inline std::vector<std::string> TinyTrainOverrides(const std::string& run_dir, int max_iterations) {
  return {"run_dir=\"" + run_dir + "\"",
          "max_iterations=" + std::to_string(max_iterations),
          "max_minutes=0",
          "torch_threads=1",
          "log_every=1",
          "checkpoint_every=0",
          "ppo.rollout_length=8",
          "ppo.epochs=1",
          "ppo.minibatches=2",
          "network.actor_hidden=[64, 64]",
          "network.critic_hidden=[64, 64]",
          "network.encoder_hidden=[32]",
          "network.adapter_hidden=[64]",
          "network.latent_dim=8",
          "env_config.num_envs=8",
          "env_config.num_threads=1"};
}

// The key=value lines of a learner's learner_result.txt.
inline std::map<std::string, std::string> ReadResult(const std::string& path) {
  std::map<std::string, std::string> kv;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    const auto eq = line.find('=');
    if (eq != std::string::npos) kv[line.substr(0, eq)] = line.substr(eq + 1);
  }
  return kv;
}

// The cluster config (proto) for a run in `run_dir` on DDS domain `domain`.
inline cluster::ClusterConfig TinyClusterProto(const std::string& run_dir, int max_iterations, int domain,
                                               int num_workers = 2) {
  cluster::ClusterConfig c;
  c.set_train(SourcePath("configs/train/g1_teacher.textproto"));
  c.set_num_workers(num_workers);
  c.set_run_dir(run_dir);
  c.mutable_dds()->set_domain_id(domain);
  c.mutable_worker()->set_num_envs(4);
  c.mutable_worker()->set_num_threads(1);
  c.mutable_worker()->set_heartbeat_period_s(0.2);
  c.mutable_learner()->set_chunks_per_update(2);
  c.mutable_learner()->set_heartbeat_period_s(0.2);
  c.mutable_learner()->set_resume_wait_s(2.0);
  c.mutable_param_server()->set_heartbeat_period_s(0.2);
  c.mutable_param_server()->set_keep_versions(4);
  for (const auto& o : TinyTrainOverrides(run_dir, max_iterations)) c.add_train_overrides(o);
  return c;
}

// Loaded in memory (no file).
inline cluster::LoadedClusterConfig TinyCluster(const std::string& run_dir, int max_iterations, int domain = 0) {
  const auto proto = TinyClusterProto(run_dir, max_iterations, domain);
  config::TrainConfig train = LoadTrainConfig(proto.train());
  for (const auto& o : proto.train_overrides()) ApplyTextProtoOverride(o, &train);
  FinishTrainConfig(&train, "tiny cluster");
  return cluster::FinishClusterConfig(proto, train, "tiny cluster");
}

}  // namespace heft::testing

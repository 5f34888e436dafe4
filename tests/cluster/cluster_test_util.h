// A tiny G1 cluster config for the cluster tests (cluster::SmallClusterConfig:
// 4 envs per worker, 8-step chunks, small networks, 2 chunks per update).
// Seconds per iteration on 2 cores, the real env, robot and learner.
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

// The cluster config (proto) for a run in `run_dir` on DDS domain `domain`
// (cluster::SmallClusterConfig with an iteration budget).
inline cluster::ClusterConfig TinyClusterProto(const std::string& run_dir, int max_iterations, int domain,
                                               int num_workers = 2) {
  return cluster::SmallClusterConfig(run_dir, domain, num_workers,
                                     {"max_iterations=" + std::to_string(max_iterations), "max_minutes=0"});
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

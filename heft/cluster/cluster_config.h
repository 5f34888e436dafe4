// Loading a ClusterConfig (proto/heft/cluster.proto) and the TrainConfig it
// names, with paths resolved and every field checked.
#pragma once

#include <string>

#include "heft/cluster.pb.h"
#include "heft/train.pb.h"

namespace heft::cluster {

struct LoadedClusterConfig {
  std::string path;  // the cluster config file ("" when built in code)
  ClusterConfig cluster;
  config::TrainConfig train;  // env loaded, defaults applied
  std::string run_dir;        // resolved
  int worker_envs = 0;        // environments per worker (resolved)
  int chunks_per_update = 0;  // resolved
};

// Throws heft::Error naming the file, field and value on any problem.
LoadedClusterConfig LoadClusterConfig(const std::string& path);

// Fills defaults and validates an in-memory config (tests, `heft cluster`).
// `train` must already be a finished TrainConfig (LoadTrainConfig).
LoadedClusterConfig FinishClusterConfig(const ClusterConfig& cluster, const config::TrainConfig& train,
                                        const std::string& source);

// Worker k's seed: train.seed + 1000 * (k + 1).
uint64_t WorkerSeed(const LoadedClusterConfig& config, int worker_index);

}  // namespace heft::cluster

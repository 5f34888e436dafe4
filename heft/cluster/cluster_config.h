// Loading a ClusterConfig (proto/heft/cluster.proto) and the TrainConfig it
// names, with paths resolved and every field checked.
#pragma once

#include <string>
#include <vector>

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

// A small G1 teacher cluster in `run_dir` on DDS domain `domain` (the tests'
// and `heft chaos cluster`'s): 4 envs per worker, 8-step chunks (64 frames an
// update of 2 chunks), 64-unit networks, one torch thread, heartbeats every
// 0.2 s, 4 versions kept, no checkpoints of its own. `budget` are train
// overrides that end the run, e.g. {"max_iterations=10"}; a few updates take
// seconds on 2 cores with the real env, robot and learner.
ClusterConfig SmallClusterConfig(const std::string& run_dir, int domain, int num_workers,
                                 const std::vector<std::string>& budget);

}  // namespace heft::cluster

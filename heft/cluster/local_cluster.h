// One machine's cluster: param_server, learner and N rollout workers as
// child processes (`heft cluster up`, `heft bench cluster`). Each service
// logs to <run_dir>/logs/<id>.log. Cyclone DDS is pinned by CYCLONEDDS_URI:
// the environment's if set, else the config's dds.config_file, else
// configs/dds/loopback.xml (never the default interface).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "heft/cluster/cluster_config.h"
#include "heft/cluster/process.h"

namespace heft::cluster {

struct LocalClusterOptions {
  std::string config_path;
  int num_workers = -1;  // -1: the config's
  std::string log_dir;   // "": <run_dir>/logs
  std::vector<std::string> extra_env;
};

// The CYCLONEDDS_URI value services of this config use ("" if the
// environment already sets one).
std::string DdsUriFor(const LoadedClusterConfig& config);

class LocalCluster {
 public:
  explicit LocalCluster(const LocalClusterOptions& options);
  ~LocalCluster();  // stops everything still running

  const LoadedClusterConfig& config() const { return config_; }
  int num_workers() const { return static_cast<int>(workers_.size()); }

  // `extra_env`: "NAME=VALUE" entries for this process only (fault injection in tests).
  void StartParamServer(const std::vector<std::string>& extra_env = {});
  void StartLearner(const std::vector<std::string>& extra_env = {});
  void StartWorker(int index, const std::vector<std::string>& extra_env = {});
  // All of the above, param_server first.
  void StartAll();

  ChildProcess& param_server() { return *param_server_; }
  ChildProcess& learner() { return *learner_; }
  ChildProcess& worker(int index) { return *workers_.at(index); }

  // SIGTERM everything, then SIGKILL what outlives grace_s.
  void StopAll(double grace_s = 10.0);
  std::string log_dir() const { return log_dir_; }

 private:
  std::vector<std::string> Env(const std::vector<std::string>& extra) const;

  LocalClusterOptions options_;
  LoadedClusterConfig config_;
  std::string log_dir_;
  std::unique_ptr<ChildProcess> param_server_, learner_;
  std::vector<std::unique_ptr<ChildProcess>> workers_;
};

}  // namespace heft::cluster

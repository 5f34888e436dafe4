#include "heft/cluster/local_cluster.h"

#include <csignal>
#include <cstdlib>
#include <filesystem>

#include "heft/common/error.h"
#include "heft/common/paths.h"

namespace heft::cluster {
namespace fs = std::filesystem;

std::string DdsUriFor(const LoadedClusterConfig& config) {
  if (const char* uri = std::getenv("CYCLONEDDS_URI"); uri != nullptr && *uri != '\0') return "";
  std::string file = config.cluster.dds().config_file();
  if (file.empty()) file = SourcePath("configs/dds/loopback.xml");
  if (!fs::exists(file)) ThrowError("{}: field dds.config_file: '{}' does not exist", config.path, file);
  return "file://" + fs::absolute(file).string();
}

LocalCluster::LocalCluster(const LocalClusterOptions& options)
    : options_(options), config_(LoadClusterConfig(options.config_path)) {
  const int n = options.num_workers >= 0 ? options.num_workers : config_.cluster.num_workers();
  if (n < 1) ThrowError("{}: {} workers: expected >= 1", options.config_path, n);
  workers_.resize(n);
  log_dir_ = options.log_dir.empty() ? (fs::path(config_.run_dir) / "logs").string() : options.log_dir;
}

LocalCluster::~LocalCluster() { StopAll(5.0); }

std::vector<std::string> LocalCluster::Env(const std::vector<std::string>& extra) const {
  std::vector<std::string> env = options_.extra_env;
  env.insert(env.end(), extra.begin(), extra.end());
  const std::string uri = DdsUriFor(config_);
  if (!uri.empty()) env.push_back("CYCLONEDDS_URI=" + uri);
  return env;
}

void LocalCluster::StartParamServer(const std::vector<std::string>& extra_env) {
  param_server_ = std::make_unique<ChildProcess>(ChildProcess::Spawn(
      {ServiceBinary("param_server"), "--config", options_.config_path, "--id", "param_server"},
      (fs::path(log_dir_) / "param_server.log").string(), Env(extra_env)));
}

void LocalCluster::StartLearner(const std::vector<std::string>& extra_env) {
  learner_ = std::make_unique<ChildProcess>(
      ChildProcess::Spawn({ServiceBinary("learner"), "--config", options_.config_path, "--id", "learner"},
                          (fs::path(log_dir_) / "learner.log").string(), Env(extra_env)));
}

void LocalCluster::StartWorker(int index, const std::vector<std::string>& extra_env) {
  const std::string id = "worker-" + std::to_string(index);
  workers_.at(index) = std::make_unique<ChildProcess>(ChildProcess::Spawn(
      {ServiceBinary("rollout_worker"), "--config", options_.config_path, "--index", std::to_string(index), "--id", id},
      (fs::path(log_dir_) / (id + ".log")).string(), Env(extra_env)));
}

void LocalCluster::StartAll() {
  StartParamServer();
  StartLearner();
  for (int k = 0; k < num_workers(); ++k) StartWorker(k);
}

void LocalCluster::StopAll(double grace_s) {
  // Workers first (so they do not wait on a learner that is going), then
  // the learner, then the store.
  for (auto& w : workers_) {
    if (w) w->Signal(SIGTERM);
  }
  for (auto& w : workers_) {
    if (w) w->Stop(grace_s);
  }
  if (learner_) learner_->Stop(grace_s);
  if (param_server_) param_server_->Stop(grace_s);
}

}  // namespace heft::cluster

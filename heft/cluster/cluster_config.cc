#include "heft/cluster/cluster_config.h"

#include <filesystem>

#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/rl/trainer.h"

namespace heft::cluster {

LoadedClusterConfig FinishClusterConfig(const ClusterConfig& cluster, const config::TrainConfig& train,
                                        const std::string& source) {
  LoadedClusterConfig c;
  c.path = source;
  c.cluster = cluster;
  c.train = train;
  auto fail_if = [&](bool bad, const char* field, double value, const char* expected) {
    if (bad) ThrowError("{}: field {}: value {}: expected {}", source, field, value, expected);
  };
  const auto& cl = c.cluster;
  fail_if(cl.num_workers() < 1, "num_workers", cl.num_workers(), ">= 1");
  fail_if(cl.learner().max_policy_lag() < 0, "learner.max_policy_lag", cl.learner().max_policy_lag(), ">= 0");
  fail_if(cl.learner().chunks_per_update() < 0, "learner.chunks_per_update", cl.learner().chunks_per_update(), ">= 0");
  fail_if(cl.learner().lag_histogram_bins() < 2, "learner.lag_histogram_bins", cl.learner().lag_histogram_bins(), ">= 2");
  fail_if(!(cl.learner().resume_wait_s() >= 0), "learner.resume_wait_s", cl.learner().resume_wait_s(), ">= 0");
  fail_if(!(cl.learner().upload_retry_s() > 0), "learner.upload_retry_s", cl.learner().upload_retry_s(), "> 0");
  fail_if(cl.worker().num_envs() < 0, "worker.num_envs", cl.worker().num_envs(), ">= 0");
  fail_if(cl.worker().num_threads() < 0, "worker.num_threads", cl.worker().num_threads(), ">= 0");
  fail_if(cl.worker().torch_threads() < 1, "worker.torch_threads", cl.worker().torch_threads(), ">= 1");
  fail_if(cl.worker().chunks_per_version() < 0, "worker.chunks_per_version", cl.worker().chunks_per_version(), ">= 0");
  fail_if(cl.worker().pipeline_depth() < 1, "worker.pipeline_depth", cl.worker().pipeline_depth(), ">= 1");
  fail_if(!(cl.worker().hub_lost_exit_s() >= 0), "worker.hub_lost_exit_s", cl.worker().hub_lost_exit_s(),
          ">= 0 (0: never exit)");
  fail_if(cl.learner().receive_queue_chunks() < 0, "learner.receive_queue_chunks", cl.learner().receive_queue_chunks(),
          ">= 0");
  fail_if(cl.learner().checkpoint_every() < 0, "learner.checkpoint_every", cl.learner().checkpoint_every(), ">= 0");
  fail_if(cl.param_server().keep_versions() < 1, "param_server.keep_versions", cl.param_server().keep_versions(), ">= 1");
  fail_if(cl.param_server().chunk_bytes() < 1024, "param_server.chunk_bytes", cl.param_server().chunk_bytes(), ">= 1024");
  const std::pair<const char*, double> periods[] = {
      {"worker.heartbeat_period_s", cl.worker().heartbeat_period_s()},
      {"learner.heartbeat_period_s", cl.learner().heartbeat_period_s()},
      {"param_server.heartbeat_period_s", cl.param_server().heartbeat_period_s()},
      {"worker.param_request_period_s", cl.worker().param_request_period_s()}};
  for (const auto& [field, period] : periods) fail_if(!(period > 0), field, period, "> 0");
  c.worker_envs = cl.worker().num_envs() > 0 ? cl.worker().num_envs() : c.train.env_config().num_envs();
  c.chunks_per_update = cl.learner().chunks_per_update() > 0 ? cl.learner().chunks_per_update() : cl.num_workers();
  c.run_dir = cl.has_run_dir() && !cl.run_dir().empty() ? cl.run_dir() : c.train.run_dir();
  return c;
}

LoadedClusterConfig LoadClusterConfig(const std::string& path) {
  auto cluster = LoadTextProto<ClusterConfig>(path);
  if (!cluster.has_train() || cluster.train().empty()) {
    ThrowError("{}: field train: must name a TrainConfig file", path);
  }
  const std::string train_path = ResolveRelativeTo(path, cluster.train());
  if (!std::filesystem::exists(train_path)) ThrowError("{}: field train: '{}' does not exist", path, train_path);
  config::TrainConfig train = LoadTrainConfig(train_path);
  if (cluster.train_overrides_size() > 0) {
    for (const auto& o : cluster.train_overrides()) {
      try {
        ApplyTextProtoOverride(o, &train);
      } catch (const Error& e) {
        ThrowError("{}: field train_overrides: {}", path, e.what());
      }
      if (o.rfind("run_dir=", 0) == 0) train.set_run_dir(ResolveRelativeTo(path, train.run_dir()));
    }
    FinishTrainConfig(&train, path);
  }
  if (cluster.has_run_dir() && !cluster.run_dir().empty()) {
    cluster.set_run_dir(std::filesystem::absolute(ResolveRelativeTo(path, cluster.run_dir())).string());
  }
  if (cluster.dds().has_config_file() && !cluster.dds().config_file().empty()) {
    // Absolute: later users (MakeServiceBus, generated configs) resolve
    // relative paths against their own file, which would apply it twice.
    cluster.mutable_dds()->set_config_file(
        std::filesystem::absolute(ResolveRelativeTo(path, cluster.dds().config_file())).string());
  }
  return FinishClusterConfig(cluster, train, path);
}

ClusterConfig SmallClusterConfig(const std::string& run_dir, int domain, int num_workers,
                                 const std::vector<std::string>& budget) {
  ClusterConfig c;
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
  c.add_train_overrides("run_dir=\"" + run_dir + "\"");
  for (const auto& o : budget) c.add_train_overrides(o);
  for (const char* o : {"torch_threads=1", "log_every=1", "checkpoint_every=0", "ppo.rollout_length=8", "ppo.epochs=1",
                        "ppo.minibatches=2", "network.actor_hidden=[64, 64]", "network.critic_hidden=[64, 64]",
                        "network.encoder_hidden=[32]", "network.adapter_hidden=[64]", "network.latent_dim=8",
                        "env_config.num_envs=8", "env_config.num_threads=1"}) {
    c.add_train_overrides(o);
  }
  return c;
}

uint64_t WorkerSeed(const LoadedClusterConfig& config, int worker_index) {
  return config.train.seed() + 1000ull * static_cast<uint64_t>(worker_index + 1);
}

}  // namespace heft::cluster

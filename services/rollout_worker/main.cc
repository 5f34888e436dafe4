// rollout_worker: a stateless rollout worker (heft/cluster/rollout_worker.h).
//   rollout_worker --config CLUSTER.textproto --index K [--id ID]
#include <cstdio>

#include <CLI/CLI.hpp>

#include "heft/cluster/cluster_config.h"
#include "heft/cluster/rollout_worker.h"
#include "heft/cluster/service_bus.h"
#include "heft/cluster/stop_signal.h"
#include "heft/common/error.h"

int main(int argc, char** argv) {
  CLI::App app{"heft rollout worker: steps MuJoCo envs with the latest parameters, streams trajectory chunks"};
  std::string config_path, id;
  int index = 0;
  app.add_option("--config", config_path, "ClusterConfig text proto")->required();
  app.add_option("--index", index, "Worker index (seed = train.seed + 1000 * (index + 1))")->capture_default_str();
  app.add_option("--id", id, "Service id (default worker-<index>)");
  CLI11_PARSE(app, argc, argv);
  if (index < 0) {
    std::fprintf(stderr, "rollout_worker: --index %d: expected >= 0\n", index);
    return 2;
  }
  if (id.empty()) id = "worker-" + std::to_string(index);
  const auto& stop = heft::cluster::InstallStopSignals();
  try {
    const auto config = heft::cluster::LoadClusterConfig(config_path);
    auto bus = heft::cluster::MakeServiceBus(config.cluster, config_path);
    heft::cluster::RolloutWorker worker(*bus, config, id, index);
    worker.Run(stop);
    return 0;
  } catch (const heft::Error& e) {
    std::fprintf(stderr, "rollout_worker: %s\n", e.what());
    return 2;
  }
}

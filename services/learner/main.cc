// learner: the distributed PPO / RMA learner (heft/cluster/learner_service.h).
//   learner --config CLUSTER.textproto [--id ID]
#include <cstdio>
#include <cstdlib>

#include <CLI/CLI.hpp>

#include "heft/cluster/cluster_config.h"
#include "heft/cluster/learner_service.h"
#include "heft/cluster/service_bus.h"
#include "heft/cluster/stop_signal.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"

int main(int argc, char** argv) {
  CLI::App app{"heft learner: consumes trajectory chunks, trains, publishes parameters"};
  std::string config_path, id = "learner";
  app.add_option("--config", config_path, "ClusterConfig text proto")->required();
  app.add_option("--id", id, "Service id")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  const auto& stop = heft::cluster::InstallStopSignals();
  try {
    const auto config = heft::cluster::LoadClusterConfig(config_path);
    auto bus = heft::cluster::MakeServiceBus(config.cluster, config_path);
    auto data_bus = heft::cluster::MakeServiceDataBus(config.cluster, config_path);
    heft::cluster::LearnerService learner(*bus, *data_bus, config, id);
    if (learner.Start(stop)) learner.Run(stop);
    // Exit without tearing down DDS: Cyclone 0.10.2 can deadlock deleting a
    // full keep-all reader (the trajectory reader, while workers still
    // write). Results, checkpoints and the final heartbeat are already out;
    // peers notice the participant's loss by its lease.
    spdlog::apply_all([](const std::shared_ptr<spdlog::logger>& l) { l->flush(); });
    std::fflush(nullptr);
    std::_Exit(0);
  } catch (const heft::Error& e) {
    std::fprintf(stderr, "learner: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "learner: internal error: %s\n", e.what());
    return 3;
  }
}

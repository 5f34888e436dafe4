// rollout_worker: a stateless rollout worker (heft/cluster/rollout_worker.h).
//   rollout_worker --config CLUSTER.textproto --index K [--id ID]
// Exits 0 on SIGINT/SIGTERM, 75 when a hub stayed unmatched for
// worker.hub_lost_exit_s (heft/cluster/hub_watch.h), 2 on a bad config.
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "heft/cluster/cluster_config.h"
#include "heft/cluster/rollout_worker.h"
#include "heft/cluster/service_bus.h"
#include "heft/cluster/stop_signal.h"
#include "heft/common/checksum.h"
#include "heft/common/error.h"

namespace {

// "auto" (compose replicas have no index): a hash of the host name, which
// is unique per container (a container id) or per machine. Trailing digits
// are not used: container ids end in arbitrary hex digits.
int AutoIndex() {
  char host[256] = "";
  ::gethostname(host, sizeof(host) - 1);
  return static_cast<int>(heft::Crc32(std::string(host)) % 100000);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"heft rollout worker: steps MuJoCo envs with the latest parameters, streams trajectory chunks"};
  std::string config_path, id, index_text = "0";
  app.add_option("--config", config_path, "ClusterConfig text proto")->required();
  app.add_option("--index", index_text, "Worker index (seed = train.seed + 1000 * (index + 1)), or auto")
      ->capture_default_str();
  app.add_option("--id", id, "Service id (default worker-<index>)");
  CLI11_PARSE(app, argc, argv);
  int index = 0;
  if (index_text == "auto") {
    index = AutoIndex();
  } else {
    try {
      size_t used = 0;
      index = std::stoi(index_text, &used);
      if (used != index_text.size() || index < 0) throw std::invalid_argument(index_text);
    } catch (const std::exception&) {
      std::fprintf(stderr, "rollout_worker: --index '%s': expected an integer >= 0 or auto\n", index_text.c_str());
      return 2;
    }
  }
  if (id.empty() && index_text == "auto") {
    char host[256] = "";
    ::gethostname(host, sizeof(host) - 1);
    id = std::string("worker-") + host;
  }
  if (id.empty()) id = "worker-" + std::to_string(index);
  const auto& stop = heft::cluster::InstallStopSignals();
  try {
    const auto config = heft::cluster::LoadClusterConfig(config_path);
    auto bus = heft::cluster::MakeServiceBus(config.cluster, config_path);
    auto data_bus = heft::cluster::MakeServiceDataBus(config.cluster, config_path);
    heft::cluster::RolloutWorker worker(*bus, *data_bus, config, id, index);
    worker.Run(stop);
    return 0;
  } catch (const heft::cluster::HubLost& e) {
    // Try again: compose's restart policy starts a new worker.
    std::fprintf(stderr, "rollout_worker: %s\n", e.what());
    return heft::cluster::kHubLostExitCode;
  } catch (const heft::Error& e) {
    std::fprintf(stderr, "rollout_worker: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rollout_worker: internal error: %s\n", e.what());
    return 3;
  }
}

// param_server: keeps the learner's parameter versions on disk and serves
// them to the cluster (heft/cluster/param_server.h).
//   param_server --config CLUSTER.textproto [--id ID] [--store DIR] [--domain N]
// Exits 0 on SIGINT/SIGTERM, 2 on a bad config or argument or a middleware
// failure (the server's receive thread's too; compose restarts it).
#include <atomic>
#include <csignal>
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>

#include "heft/cluster/run_dir.h"
#include "heft/cluster/param_server.h"
#include "heft/cluster/service_bus.h"
#include "heft/cluster/service_identity.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/text_proto.h"

namespace {

std::atomic<bool> g_stop{false};

// Only sets the flag: the server notices it between polls.
void OnSignal(int) { g_stop.store(true); }

struct Options {
  std::string config;
  std::string id;
  std::string store;
  int domain = -1;  // -1: the config's dds.domain_id
};

int Serve(const Options& o) {
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  auto config = heft::LoadTextProto<heft::cluster::ClusterConfig>(o.config);
  if (o.domain >= 0) config.mutable_dds()->set_domain_id(o.domain);
  heft::cluster::ValidateParamServerConfig(config.param_server(), o.config);
  const std::string store =
      !o.store.empty()
          ? o.store
          : (std::filesystem::path(heft::cluster::ResolveRunDir(config, o.config)) / config.param_server().store_dir())
                .string();
  const std::string id = o.id.empty() ? heft::cluster::DefaultServiceId("param_server") : o.id;
  auto bus = heft::cluster::MakeServiceBus(config, o.config);
  heft::cluster::ParamServer server(*bus, config.param_server(), store, id);
  server.Run(g_stop);
  heft::GetLogger("param_server")->info("{}: stopped; latest version {}", id, server.latest_version());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"param_server: stores the learner's parameter versions and serves them to the cluster"};
  Options o;
  app.add_option("--config", o.config, "ClusterConfig text proto")->required();
  app.add_option("--id", o.id, "Service id (default param_server-<host>-<pid>)");
  app.add_option("--store", o.store, "Store directory (default <run_dir>/<param_server.store_dir>)");
  app.add_option("--domain", o.domain, "DDS domain (overrides dds.domain_id)")->check(CLI::Range(0, 232));
  CLI11_PARSE(app, argc, argv);
  try {
    return Serve(o);
  } catch (const heft::Error& e) {
    heft::GetLogger("param_server")->error("{}", e.what());
    return 2;
  } catch (const std::exception& e) {
    heft::GetLogger("param_server")->critical("unexpected error: {}", e.what());
    return 3;
  }
}

// g1_bridge: on the robot PC, between the teleop gateway (LCM) and a
// Unitree G1's low-level DDS interface (rt/lowcmd, rt/lowstate).
//   g1_bridge --config configs/robot_io/g1_bridge.textproto [--interface IF]
//             [--dry-run] [--duration S] [--lcm-url URL]
// Exits 0 on SIGINT/SIGTERM or after --duration, printing a key=value
// summary; 2 on a bad config or argument.
#include <atomic>
#include <csignal>
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/robot/robot_model.h"
#include "heft/robot_io/g1_bridge.h"
#include "heft/robot_io/g1_bridge_service.h"

namespace {

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop.store(true); }

}  // namespace

int main(int argc, char** argv) {
  using namespace heft;
  CLI::App app{"g1_bridge: the teleop gateway's LCM commands to a Unitree G1's rt/lowcmd, rt/lowstate back"};
  std::string config_path = SourcePath("configs/robot_io/g1_bridge.textproto"), interface_name, lcm_url;
  bool dry_run = false;
  G1BridgeRunOptions run;
  app.add_option("--config", config_path, "G1BridgeConfig text proto")->capture_default_str();
  app.add_option("--interface", interface_name, "Network interface of the robot's link (overrides the config's)");
  app.add_flag("--dry-run", dry_run, "Print what would be sent (1 Hz); send nothing on rt/lowcmd");
  app.add_option("--duration", run.duration_s, "Seconds to run (0: until SIGINT/SIGTERM)")->capture_default_str();
  app.add_option("--lcm-url", lcm_url, "LCM URL (overrides the config's)");
  CLI11_PARSE(app, argc, argv);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  try {
    config::G1BridgeConfig config = LoadTextProto<config::G1BridgeConfig>(config_path);
    if (!interface_name.empty()) config.set_interface(interface_name);
    if (dry_run) config.set_dry_run(true);
    if (!lcm_url.empty()) config.set_lcm_url(lcm_url);
    ValidateG1BridgeConfig(config, config_path);
    auto robot = RobotModel::Load(SourcePath("configs/robots/" + config.robot() + ".textproto"));
    G1Bridge bridge(robot, config);
    const G1BridgeRunSummary summary = RunG1Bridge(bridge, run, g_stop);
    std::printf("g1_bridge: %s\n", summary.Describe().c_str());
    return 0;
  } catch (const Error& e) {
    std::fprintf(stderr, "g1_bridge: %s\n", e.what());
    return 2;
  }
}

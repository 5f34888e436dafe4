// teleop_gateway: live VR -> retarget -> student + adapter at 50 Hz ->
// safety layer -> joint commands, over LCM (heft/teleop/gateway.h).
//   teleop_gateway [--config configs/teleop/l7.textproto] [--policy EXPORT]
//                  [--deploy deploy.yaml] [--duration S] [--auto-engage]
//                  [--lcm-url URL]
// --policy may be a peer's ONNX tracking policy (BeyondMimic,
// unitree_rl_mjlab), with its deploy.yaml (--deploy) or its metadata.
// Starts PASSIVE; an operator (`heft teleop mode standby|policy|passive|
// damping|estop`) moves it on. Exits 0 on SIGINT/SIGTERM or after
// --duration, printing a key=value summary; 2 on a bad config or argument.
#include <atomic>
#include <csignal>
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/env_config.h"
#include "heft/teleop/gateway.h"
#include "heft/teleop/gateway_service.h"
#include "heft/transport/lcm_endpoint.h"

namespace {

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop.store(true); }

}  // namespace

int main(int argc, char** argv) {
  using namespace heft;
  CLI::App app{"teleop_gateway: VR teleoperation of the robot through the deployed student, over LCM"};
  std::string config_path = SourcePath("configs/teleop/l7.textproto"), policy, deploy, lcm_url;
  GatewayRunOptions run;
  app.add_option("--config", config_path, "TeleopConfig text proto")->capture_default_str();
  app.add_option("--policy", policy,
                 "Deployable export, or a peer's ONNX policy (overrides the config's policy and peer_deploy)");
  app.add_option("--deploy", deploy, "A peer ONNX policy's deploy.yaml (default: its ONNX metadata)");
  app.add_option("--duration", run.duration_s, "Seconds to run (0: until SIGINT/SIGTERM)")->capture_default_str();
  app.add_flag("--auto-engage", run.auto_engage, "Request standby, then policy, by itself (sim-to-sim runs)");
  app.add_option("--lcm-url", lcm_url, "LCM URL (overrides the config's)");
  app.add_option("--fault-corrupt-crc-every", run.corrupt_crc_every, "Tests: corrupt every Nth command's CRC");
  CLI11_PARSE(app, argc, argv);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  try {
    config::TeleopConfig config = LoadTeleopConfig(config_path);
    if (!policy.empty()) {
      config.set_policy(policy);
      config.set_peer_deploy(deploy);
    } else if (!deploy.empty()) {
      config.set_peer_deploy(deploy);
    }
    if (!lcm_url.empty()) config.set_lcm_url(lcm_url);
    auto robot = RobotModel::Load(SourcePath("configs/robots/" + config.robot() + ".textproto"));
    const std::string env_path = config.env_config().empty()
                                     ? SourcePath("configs/env/" + config.robot() + "_tracking.textproto")
                                     : config.env_config();
    const config::EnvConfig env = LoadEnvConfig(env_path);
    const auto layouts = BuildObsLayouts(env, robot->num_joints(), robot->num_keypoints());
    TeleopGateway gateway(config, robot, env, LoadTeleopPolicy(config.policy(), *robot, layouts.student, config.peer_deploy()));
    std::printf("%s\n", gateway.Describe().c_str());
    std::fflush(stdout);
    LcmEndpoint lcm(config.lcm_url());
    run.status_hz = config.status_hz();
    const GatewayRunSummary summary = RunGateway(gateway, lcm, run, g_stop);
    for (const auto& t : gateway.transitions()) {
      std::printf("transition t=%.3f %s -> %s: %s\n", t.time_us / 1e6, TeleopModeName(t.from), TeleopModeName(t.to),
                  t.cause.c_str());
    }
    std::printf("teleop_gateway: %s\n", summary.Describe().c_str());
    return 0;
  } catch (const Error& e) {
    std::fprintf(stderr, "teleop_gateway: %s\n", e.what());
    return 2;
  }
}

// heft: the command-line tool (simulation demo and benchmarks so far).
#include <cstdio>

#include <CLI/CLI.hpp>

#include "apps/heft/commands.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"

int main(int argc, char** argv) {
  CLI::App app{"heft: heavy-payload humanoid motion tracking (HEFT)"};
  app.require_subcommand(1);

  heft::cli::SimDemoOptions demo;
  auto* demo_cmd = app.add_subcommand("demo", "Short simulation demo: G1 and L7 track built-in clips");
  demo_cmd->add_option("--robots", demo.robots, "Comma-separated robots")->capture_default_str();
  demo_cmd->add_option("--seconds", demo.seconds, "Seconds per clip")->capture_default_str();

  auto* bench = app.add_subcommand("bench", "Benchmarks (each prints key=value as its last line)");
  bench->require_subcommand(1);
  heft::cli::BenchSimOptions bench_sim;
  auto* bench_sim_cmd = bench->add_subcommand("sim", "Batched env vs bare mj_step x substeps");
  bench_sim_cmd->add_option("--robot", bench_sim.robot, "g1, l7 or a RobotSpec path")->capture_default_str();
  bench_sim_cmd->add_option("--envs-per-thread", bench_sim.envs_per_thread, "Envs per thread")->capture_default_str();
  bench_sim_cmd->add_option("--seconds", bench_sim.seconds, "Seconds per measurement")->capture_default_str();
  bench_sim_cmd->add_option("--set", bench_sim.overrides, "EnvConfig override field.path=value (repeatable)");

  CLI11_PARSE(app, argc, argv);
  try {
    if (demo_cmd->parsed()) return heft::cli::SimDemo(demo);
    if (bench_sim_cmd->parsed()) return heft::cli::BenchSim(bench_sim);
  } catch (const heft::Error& e) {
    heft::GetLogger("heft")->error("{}", e.what());
    return 2;
  } catch (const std::exception& e) {
    heft::GetLogger("heft")->critical("unexpected error: {}", e.what());
    return 3;
  }
  return 1;
}

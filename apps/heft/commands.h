// Subcommands of the `heft` tool. Each returns a process exit code and
// reports bad input as heft::Error (caught in main).
#pragma once

#include <string>
#include <vector>

namespace heft::cli {

struct BenchSimOptions {
  std::string robot = "g1";
  int envs_per_thread = 16;
  double seconds = 2.0;
  // EnvConfig overrides, "field.path=value".
  std::vector<std::string> overrides;
};
int BenchSim(const BenchSimOptions& options);

struct SimDemoOptions {
  std::string robots = "g1,l7";
  double seconds = 4.0;
};
int SimDemo(const SimDemoOptions& options);

// configs/robots/<name>.textproto, or `name` itself if it is a path.
std::string RobotSpecPath(const std::string& name);

}  // namespace heft::cli

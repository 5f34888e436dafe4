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

struct BenchSolverOptions {
  std::string robot = "l7";
  double seconds = 4.0;     // per clip
  double payload_kg = 20.0;  // the loaded cases' total two-hand load
};
int BenchSolver(const BenchSolverOptions& options);

struct SimDemoOptions {
  std::string robots = "g1,l7";
  double seconds = 4.0;
};
int SimDemo(const SimDemoOptions& options);

// configs/robots/<name>.textproto, or `name` itself if it is a path.
// Throws heft::Error if there is no such spec.
std::string RobotSpecPath(const std::string& name);

}  // namespace heft::cli

#include "heft/env.pb.h"
#include "heft/motion/motion_set.h"
#include "heft/robot/robot_model.h"

namespace heft::cli {

// configs/env/<robot>_tracking.textproto when `robot_name` is a plain name
// and that file exists, else the paper defaults for the robot's spec.
config::EnvConfig EnvConfigFor(const std::string& robot_name, const RobotModel& robot);

// The built-in clips (standing, squat_sway), 10 s each.
std::shared_ptr<MotionSet> BuiltinMotions(const RobotModel& robot);

}  // namespace heft::cli

// `heft bench teleop`: the teleop gateway's cost and latency.
//   0. the bare student + adapter inference (paper size, one core) on every
//      matrix-vector kernel this CPU has (heft/rl/gemv.h) at fp32, fp16 and
//      int8 weights, against the baseline kernel at fp32 (what every build
//      ran before the dispatch); the read bandwidth for the weights' bytes,
//      resident and from DRAM (the floor); the action error of each
//      precision on the shipped G1 student, over observations recorded
//      from its own rollouts;
//   1. compute per tick (one core, no I/O), paper-size student + adapter
//      (configs/train/l7_student_paper.textproto) at --precision on the
//      kernel the gateway picks: the gateway's Tick (retarget, reference
//      window, observation, inference, limits, CRC) against the bare
//      student + adapter inference, p50 and p99;
//   2. VR frame to command on the wire over LCM (UDP multicast inside the
//      benchmark's own network namespace; memq:// when it cannot make one),
//      against LCM's own one-way latency for a command-sized message;
//   3. tick jitter of the 50 Hz loop.
// With --interface unitree (G1 only) part 2 runs g1_bridge as its own
// process and the robot on Unitree DDS here (rt/lowstate out, rt/lowcmd
// in, on lo): the VR frame to the LowCmd_ at the robot is reported next to
// the VR frame to the gateway's command on LCM, measured in the same run.
// --soak-minutes: only the fault soak (bench_teleop_soak.h).
#pragma once

#include <cstdint>
#include <string>

namespace heft::cli {

struct BenchTeleopOptions {
  std::string robot = "l7";
  std::string train_config;  // "" = configs/train/<robot>_student_paper.textproto
  int ticks = 2000;          // part 1
  double seconds = 6.0;      // part 2 (and the jitter)
  std::string precision = "fp16";  // the gateway's weights in part 1
  // Part 0's action error: a trained export ("" = models/g1/policies/student.policy).
  std::string error_policy;
  int error_observations = 10000;
  std::string interface = "lcm";  // or "unitree" (G1)
  // > 0: only the fault soak (bench_teleop_soak.h), this many minutes.
  double soak_minutes = 0;
  uint64_t seed = 1;
};
// `argv0` and `args` re-run the benchmark inside `unshare -n` for part 2.
int BenchTeleop(const BenchTeleopOptions& options, int argc, char** argv);

}  // namespace heft::cli

// `heft eval` (a policy on an evaluation split over a payload grid) and
// `heft eval compare` (runs side by side). The logic lives in heft/eval.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace heft::cli {

struct EvalOptions {
  std::string policy;
  std::string robot;
  std::string motions;      // d_vr | d_random | d_dynamic | a library directory
  std::string splits;       // where named splits live (default runs/<robot>/splits)
  std::string payload = "0";
  int rollouts = 1;
  double segment_s = 0;
  std::string out;          // default runs/eval/<label>_<split>
  std::string label;        // default: the policy file's stem
  std::string split_name;   // the split's name in tables (default: --motions's name or the library's folder)
  int threads = 2;
  bool noise = false;
  bool randomize = false;
  // Also write recorded_rollouts.csv + recording.txt for `heft view RUN`.
  bool record = false;
  uint64_t seed = 1;
  // Teacher checkpoints: privileged blocks held at their training mean.
  std::vector<std::string> mask_privileged;
  // A peer's ONNX policy: its deploy.yaml (default: the ONNX metadata).
  std::string deploy;
  // Sim-to-sim: also evaluate on this MJCF of the same robot.
  std::string model;
};
int EvalCommand(const EvalOptions& options);

struct EvalCompareOptions {
  std::vector<std::string> runs;  // run directories (or eval.csv files)
  std::string out;                // default runs/eval/compare
};
int EvalCompare(const EvalCompareOptions& options);

}  // namespace heft::cli

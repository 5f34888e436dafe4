// `heft eval`'s inputs and its payload sweep: load grids, the evaluation
// splits of Sec. "Setup" (D_VR, D_random, D_dynamic) and one metrics row per
// total load.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "heft/eval/metrics.h"
#include "heft/eval/rollout.h"
#include "heft/motion/motion_set.h"
#include "heft/robot/robot_model.h"

namespace heft {

// The highest total two-hand load a sweep may ask for (kg): twice the
// paper's largest training cap (30 kg), well past both robots' limits.
constexpr double kMaxEvalLoadKg = 60.0;

// "low:high:step" (kg, ascending; e.g. "0:30:5" = 0, 5, ..., 30) or one
// load ("10"). Throws heft::Error quoting the text unless the numbers parse,
// 0 <= low <= high <= 60 kg, step > 0 when low < high, and the grid ends on
// high (high - low a multiple of step).
std::vector<double> ParsePayloadGrid(const std::string& text);

// The named splits, as the motion pipeline writes them: d_random/ and
// d_dynamic/ by `heft motion split` (clips labeled with that split), d_vr/ a
// paired library (`heft motion pair`, then `reconstruct`: every clip has a
// raw VR-like stream and its clean pair).
const std::vector<std::string>& EvalSplitNames();

struct EvalSplit {
  std::string name;  // d_vr, d_random, d_dynamic, or the library's folder name
  std::string dir;   // the library directory
};

// `spec` is a split name, looked up as `splits_dir`/<name>, or the path of a
// library directory. Throws heft::Error "split 'X' does not exist: ..."
// listing the names and where they were looked for.
EvalSplit ResolveEvalSplit(const std::string& spec, const std::string& splits_dir);

// Opens and loads the split for `robot`. Throws heft::Error naming the
// library if it is for another robot, is empty, or does not hold what its
// name says: d_vr a clip without a raw stream, d_random/d_dynamic a clip
// labeled with another split (e.g. a training clip).
std::shared_ptr<const MotionSet> LoadEvalSplit(const EvalSplit& split, const RobotModel& robot);

// One line of the sweep: a policy on a split at one total load.
struct SweepRow {
  std::string policy;  // label
  std::string robot;
  std::string split;
  double load_kg = 0;
  EvalMetrics metrics;
};

struct SweepResult {
  std::vector<SweepRow> rows;                 // one per load, ascending
  std::vector<RolloutTrace> rollouts;         // every load's rollouts, in order
};

// Runs RunRollouts at every load of `loads_kg` (options.payload_kg is
// replaced). `keep_rollouts` false drops the per-frame traces after each
// load (the rows are the same). Throws heft::Error as RunRollouts does.
SweepResult RunPayloadSweep(const config::EnvConfig& training, std::shared_ptr<const RobotModel> robot,
                            std::shared_ptr<const MotionSet> motions, const BatchPolicy& policy,
                            const std::vector<double>& loads_kg, const RolloutOptions& options,
                            const std::string& policy_label, const std::string& split_name, bool keep_rollouts);

}  // namespace heft

// The WPC cap trace (Appendix figure "Example WPC label and sampled load
// trace"): a motion's cap per window against time as a step curve, with the
// loads a training env samples for that motion over it. SVG written by
// hand: no plotting library.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "heft/env.pb.h"
#include "heft/motion/motion_set.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/payload.h"
#include "heft/wpc/expert.h"

namespace heft {

// One sampled load: the clip time the payload model was last updated at
// and the total load it sampled for that time's window (kg), before the
// start ramp and window blending (Eq. window_load_sample's F).
struct LoadSample {
  double t_s = 0;
  double load_kg = 0;
};

struct TraceSamplingOptions {
  int num_envs = 16;
  int num_threads = 1;
  // Control steps; 0 = the clip's length.
  int steps = 0;
  // WPC training progress p.
  double progress = 1.0;
  uint64_t seed = 1;
};

// Steps a training env on `motion` alone and records, after every reset and
// step, each env's (clip time, sampled load). `training_config` is used as
// training would use it (randomization, noise and resets included) and
// takes its caps from `caps`, or from its payload.caps_file when `caps` is
// null. `policy` acts (null: hold the default pose; the loads do not depend
// on it except through resets). Throws heft::Error on a bad config or caps
// file.
std::vector<LoadSample> SampleTrainingLoads(const config::EnvConfig& training_config,
                                            std::shared_ptr<const RobotModel> robot, const ReferenceMotion& motion,
                                            std::shared_ptr<const WindowCaps> caps, ExpertPolicy* policy,
                                            const TraceSamplingOptions& options = {});

// The SVG document: <svg> root with data-x-max (s) and data-y-max (kg) for
// the axes' ranges, a <rect class="plot-area">, then one <path> per series:
// class="cap" (the step curve, window k at caps_kg[k] over [k T_w,
// (k+1) T_w)) and class="load" (one dot per sample). Throws heft::Error if
// window_s <= 0 or a value is negative or not finite.
std::string CapTraceSvg(const std::string& motion_name, const std::vector<double>& caps_kg, double window_s,
                        const std::vector<LoadSample>& samples);

// Writes CapTraceSvg(...) atomically. Throws heft::Error naming the path.
void WriteCapTraceSvg(const std::string& path, const std::string& motion_name, const std::vector<double>& caps_kg,
                      double window_s, const std::vector<LoadSample>& samples);

}  // namespace heft

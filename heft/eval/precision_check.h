// What reduced-precision weights (heft export --precision) cost a deployed
// student: its actions against float32 on observations recorded from its
// own closed-loop rollouts, and its tracking closed loop.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "heft/motion/motion_set.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/gemv.h"
#include "heft/robot/robot_model.h"

namespace heft {

// The clips the error is measured on: `count` procedural walks, turns,
// squats, reaches and lifts of a seed no shipped policy was trained on
// (4242), 8 s (400 control steps) each.
std::shared_ptr<MotionSet> PrecisionCheckClips(const RobotModel& robot, int count);

// Student observations [count][dim] recorded from `policy`'s (an export)
// deterministic-action rollouts of `motions` in the env config it was
// trained in, with its observation noise and domain randomization on as in
// training (no pushes or payload), in step order, at most `count` rows. The
// baseline kernel acts, so the set is the same on every CPU. Throws heft::Error naming `source` if
// the export carries no env config or its layout differs.
std::vector<float> RecordStudentObservations(const Checkpoint& policy, const std::string& source,
                                             std::shared_ptr<const RobotModel> robot,
                                             std::shared_ptr<const MotionSet> motions, int count);

struct PrecisionError {
  int observations = 0;
  double max_action_error = 0;   // max over observations and joints, normalized action units
  double mean_action_error = 0;  // mean |a - a_fp32| over observations and joints
};

// `policy` (a float32 export; an error otherwise, naming deploy_weights)
// with its weights rounded to `encoding` (QuantizeDeployable) against its
// float32 weights, both on `kernel`, over `observations` [n][policy's
// observation dim].
PrecisionError MeasurePrecisionError(const Checkpoint& policy, const std::string& source,
                                     config::TensorEncoding encoding, const std::vector<float>& observations,
                                     GemvKernel kernel);

}  // namespace heft

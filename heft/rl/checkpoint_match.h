// Whether a training checkpoint fits the robot and env it is about to run
// in: its robot, observation layouts, joint count and (given the env)
// action mapping and encoder inputs. Torch-free, so the torch-free
// consumers of checkpoints (the WPC expert, heft eval's loaders, the
// cluster's services) check them the way training does.
#pragma once

#include <string>

#include "heft/env.pb.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/observation_layout.h"
#include "heft/train.pb.h"

namespace heft {

// Throws naming `source` if the manifest's robot, layouts or joint count
// differ from the env's.
// With `env` (the config it is about to run in), also the action mapping
// and the encoder's hidden blocks.
void CheckCheckpointMatches(const config::CheckpointManifest& manifest, const RobotModel& robot,
                            const EnvObsLayouts& layouts, const std::string& source,
                            const config::EnvConfig* env = nullptr);

}  // namespace heft

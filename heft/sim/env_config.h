// EnvConfig loading: defaults from the paper, validation with errors that
// name the file and field.
#pragma once

#include <string>

#include "heft/env.pb.h"

struct mjModel_;

namespace heft {

// Sets `model`'s solver, iterations and tolerance from `physics` (unset
// fields keep the model file's).
void ApplyPhysicsConfig(const config::PhysicsConfig& physics, mjModel_* model);

// Fills every unset field with its paper value (reward weights and sigmas,
// reference/history steps, randomization ranges). Fields already set are
// kept.
void ApplyEnvDefaults(config::EnvConfig* config);

// Checks ranges and consistency. `source` names the config in messages.
// Throws heft::Error "SOURCE: field F: value V: expected ...".
void ValidateEnvConfig(const config::EnvConfig& config, const std::string& source);

// Parses `path`, applies defaults, resolves `robot` relative to the file
// and validates. Throws heft::Error on any problem.
config::EnvConfig LoadEnvConfig(const std::string& path);

// Success under evaluation and WPC labeling is the paper's: "completes with
// no termination" under its terminations, which have no horizontal term.
// Clears the training aid termination.root_xy_error_m (the CPU configs');
// e_XY reports the drift instead.
void UsePaperTerminations(config::EnvConfig* config);

// The disturbance curriculum's strength s in [0, 1] at training progress p
// (see DisturbanceCurriculum in env.proto).
double DisturbanceStrength(const config::DisturbanceCurriculum& curriculum, double progress);

// An EnvConfig with defaults applied for the robot spec at `robot_spec_path`.
config::EnvConfig DefaultEnvConfig(const std::string& robot_spec_path);

// Number of physics substeps per control step.
int SubstepsPerControlStep(const config::EnvConfig& config);

}  // namespace heft

// `heft robot sim`: a MuJoCo process that behaves like the robot's
// low-level interface over LCM. It publishes robot_state_t at the physics
// rate (500 Hz) and sim_truth_t at 50 Hz, and applies the latest valid
// robot_command_t every physics step:
//   tau = clip(kp (q_des - q) + kd (dq_des - dq) + tau_ff, +-ctrlrange).
// Commands with a bad CRC, the wrong num_joints or out-of-range values are
// dropped and counted. With no valid command for command_timeout_ms it
// applies damping only (kp = 0, the RobotSpec's kd), like a robot's
// low-level watchdog.
//
// With interface kUnitree it speaks a Unitree G1's own DDS interface instead
// of LCM for state and commands (heft/transport/unitree_dds.h): LowState_ on
// rt/lowstate at the physics rate (motor slot j = RobotSpec joint j, sealed
// with Unitree's CRC) and LowCmd_ from rt/lowcmd, whose CRC, values and
// gains it checks as it checks LCM commands (a motor with mode 0 gets no
// torque). sim_truth_t stays on LCM.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "heft/robot/robot_model.h"
#include "heft/transport/unitree_dds.h"

namespace heft {

enum class SimRobotInterface { kLcm, kUnitree };

struct SimRobotOptions {
  // "" = DefaultLcmUrl().
  std::string lcm_url;
  SimRobotInterface interface = SimRobotInterface::kLcm;
  // kUnitree: the DDS side (interface_name required) and the mode_machine
  // value its LowState_ reports.
  unitree::DdsOptions dds;
  int mode_machine = 5;
  double physics_hz = 500.0;
  // sim_truth_t every this many physics steps (50 Hz at 500 Hz).
  int truth_every_steps = 10;
  double command_timeout_ms = 100.0;
  // An elastic band holds the pelvis at its start pose for this much sim
  // time (unitree_mujoco's ElasticBand, as a 6-dof spring-damper).
  double gantry_s = 0.0;
  // Sim seconds to run; 0 = until the stop flag.
  double duration_s = 0.0;
  // Behind the wall clock by more than this, the pacer stops catching up
  // and restarts its schedule from now (counted in resyncs).
  double max_lag_ms = 100.0;
};

struct SimRobotSummary {
  int64_t steps = 0;
  int64_t late_steps = 0;  // started more than one physics step behind schedule
  int64_t resyncs = 0;
  double max_late_ms = 0;
  int64_t states_published = 0;
  int64_t truth_published = 0;
  int64_t commands_received = 0;  // decoded robot_command_t
  int64_t commands_applied = 0;   // accepted (valid) commands
  int64_t dropped_crc = 0;
  int64_t dropped_num_joints = 0;
  int64_t dropped_invalid = 0;
  int64_t dropped_undecodable = 0;
  int64_t dropped_stale = 0;  // seq not after the applied command's, while it is live
  int64_t lowcmd_damping = 0;  // kUnitree: applied LowCmd_s with every kp 0 (damping)
  int64_t watchdog_events = 0;  // transitions into damping after a command timeout
  int64_t damping_steps = 0;    // steps without a live command (damping only)
  int64_t gantry_steps = 0;
  double sim_time_s = 0;
  double wall_s = 0;
  double final_base_height_m = 0;

  // One line of key=value pairs.
  std::string Describe() const;
};

// Runs the simulated robot until options.duration_s of sim time has passed
// or `stop` becomes true. Throws heft::Error on bad options or if the LCM
// URL cannot be opened. Single-threaded.
SimRobotSummary RunSimRobot(std::shared_ptr<const RobotModel> robot, const SimRobotOptions& options,
                            const std::atomic<bool>& stop);

}  // namespace heft

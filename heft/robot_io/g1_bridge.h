// The G1 bridge: heft's LCM robot interface (robot_command_t in,
// robot_state_t out, joints in RobotSpec order) on one side, a Unitree G1's
// own DDS interface (Unitree SDK2 LowCmd_ on rt/lowcmd, LowState_ on
// rt/lowstate) on the other. G1Bridge is the I/O-free logic, driven by
// tests on a synthetic clock; RunG1Bridge (g1_bridge_service.h) moves it
// over LCM and Cyclone.
//
// Safety, repeated here after the gateway's:
// - No LowCmd_ carries a position command without a fresh robot_command_t:
//   CRC-valid (SealCommand's), stamped at most command_timeout_ms before its
//   arrival (the gateway's CLOCK_REALTIME: the bridge runs on its machine),
//   within the RobotSpec's torque limits and, for joints with kp > 0, its
//   joint ranges, and received at most command_timeout_ms ago; and the
//   robot's state must be live (state_timeout_ms), as the gateway requires.
//   Otherwise the bridge sends damping (kp = 0, kd = RobotSpec kd x
//   damping_kd_scale, tau = 0) and counts a watchdog event when a followed
//   command is lost; before the first accepted command it sends nothing.
// - No robot_state_t is published from a LowState_ with a bad CRC, a
//   non-finite value, a tick that does not advance, or (check_motor_slots)
//   motor slots that are not the configured robot's.
// - Joint j of the RobotSpec is motor slot j, checked at construction
//   against G1's motor index order (kG1MotorNames); slots past the robot's
//   get mode 0 and zero gains. mode_machine echoes the robot's latest valid
//   LowState_ (as the SDK's examples do), so nothing is sent before one.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "heft/robot/robot_model.h"
#include "heft/teleop.pb.h"
#include "heft/transport/lcm_messages.h"
#include "heft/transport/unitree_messages.h"

namespace heft {

// Unitree G1 (29 DoF) motor index order: the DDS slot of each joint
// (docs/robots.md, G1; unitree_mujoco's g1_29dof body order).
inline constexpr std::array<const char*, 29> kG1MotorNames = {
    "left_hip_pitch_joint",      "left_hip_roll_joint",       "left_hip_yaw_joint",     "left_knee_joint",
    "left_ankle_pitch_joint",    "left_ankle_roll_joint",     "right_hip_pitch_joint",  "right_hip_roll_joint",
    "right_hip_yaw_joint",       "right_knee_joint",          "right_ankle_pitch_joint", "right_ankle_roll_joint",
    "waist_yaw_joint",           "waist_roll_joint",          "waist_pitch_joint",      "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",  "left_shoulder_yaw_joint",   "left_elbow_joint",       "left_wrist_roll_joint",
    "left_wrist_pitch_joint",    "left_wrist_yaw_joint",      "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint", "right_shoulder_yaw_joint",  "right_elbow_joint",      "right_wrist_roll_joint",
    "right_wrist_pitch_joint",   "right_wrist_yaw_joint"};

// Throws heft::Error naming `source`, the field and the value if `robot`'s
// joints are not G1's motors in motor index order.
void CheckG1MotorOrder(const RobotModel& robot, const std::string& source);

// Throws heft::Error naming `source` and the field of the first invalid
// value (no interface, mode_pr not 0/1, non-positive rates or time-outs).
void ValidateG1BridgeConfig(const config::G1BridgeConfig& config, const std::string& source);

struct G1BridgeCounters {
  int64_t commands_received = 0;
  int64_t commands_accepted = 0;
  int64_t commands_rejected_crc = 0;
  int64_t commands_rejected_age = 0;      // stamped more than the time-out away
  int64_t commands_rejected_invalid = 0;  // counts, values or limits
  int64_t commands_rejected_stale = 0;    // seq not after the live command's
  int64_t lowcmd_made = 0;                // every LowCmd_ NextLowCmd returned
  int64_t lowcmd_damping = 0;             // of them, damping
  int64_t watchdog_events = 0;            // a followed command went stale: damping
  int64_t state_damping_events = 0;       // the robot's state went stale under a live command: damping
  int64_t states_received = 0;
  int64_t states_published = 0;
  int64_t states_rejected_crc = 0;
  int64_t states_rejected_invalid = 0;  // non-finite values
  int64_t states_rejected_tick = 0;     // tick not after the last published one
  int64_t states_rejected_motors = 0;   // check_motor_slots
  int64_t state_timeouts = 0;           // no valid state for state_timeout_ms

  // One line of key=value pairs.
  std::string Describe() const;
};

class G1Bridge {
 public:
  // Throws heft::Error if the config is invalid or the robot is not a G1 in
  // motor index order.
  G1Bridge(std::shared_ptr<const RobotModel> robot, const config::G1BridgeConfig& config);

  // A command from the gateway, at `now_ns` (monotonic) and `realtime_us`
  // (CLOCK_REALTIME, against its stamp). Returns "" if it is now the command
  // to follow, else why not (also counted).
  std::string OnCommand(const heft_lcm::robot_command_t& cmd, int64_t now_ns, int64_t realtime_us);

  // A state from the robot. Returns "" and fills *out (joints in RobotSpec
  // order, timestamp_us = `realtime_us`) if it may be published, else why
  // not (also counted).
  std::string OnLowState(const unitree::LowState& state, int64_t now_ns, int64_t realtime_us,
                         heft_lcm::robot_state_t* out);

  // The LowCmd_ to send at `now_ns`, sealed: the fresh command, or damping
  // once it (or the robot's state) is stale; nullopt before the first
  // accepted command or the first valid state. Counts what it returns; call
  // it once per send.
  std::optional<unitree::LowCmd> NextLowCmd(int64_t now_ns);

  // Called once per loop: counts a state time-out when states stop.
  void CheckStateTimeout(int64_t now_ns);

  bool command_live(int64_t now_ns) const;
  bool state_live(int64_t now_ns) const;
  const G1BridgeCounters& counters() const { return counters_; }
  const config::G1BridgeConfig& config() const { return config_; }

 private:
  std::shared_ptr<const RobotModel> robot_;
  config::G1BridgeConfig config_;
  int nq_;
  G1BridgeCounters counters_;
  heft_lcm::robot_command_t command_;
  bool have_command_ = false, was_live_ = false;
  int64_t command_ns_ = 0;
  bool have_state_ = false, state_timed_out_ = false;
  int64_t state_ns_ = 0;
  uint32_t last_tick_ = 0;
  uint8_t mode_machine_ = 0;
};

// Human-readable lines for one LowCmd_ (a dry run's print): mode_pr,
// mode_machine, and each used slot's mode, q, dq, kp, kd, tau.
std::string DescribeLowCmd(const unitree::LowCmd& cmd, int num_joints);

}  // namespace heft

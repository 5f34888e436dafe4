// `heft robot sim` and `heft vr replay`: the robot and the VR rig over LCM
// (heft/teleop), for the teleop gateway; `heft teleop mode`: the operator.
#pragma once

#include <string>
#include <vector>

namespace heft::cli {

struct RobotSimOptions {
  std::string robot = "l7";
  std::string lcm_url;  // "" = $LCM_DEFAULT_URL or udpm://239.255.76.67:7667?ttl=0
  double command_timeout_ms = 100.0;
  double gantry_s = 0.0;
  double duration_s = 0.0;
  // "lcm" (heft's robot_state_t / robot_command_t) or "unitree" (a G1's
  // rt/lowstate / rt/lowcmd over DDS, on dds_interface).
  std::string interface = "lcm";
  std::string dds_interface;
  int dds_domain = 0;
  std::vector<std::string> dds_peers;
  int mode_machine = 5;
};
int RobotSim(const RobotSimOptions& options);

// heft robot import MJCF --out DIR [--name NAME] (heft/robot/mjcf_import.h).
int RobotImport(const std::string& mjcf, const std::string& out_dir, const std::string& name);

struct VrReplayCliOptions {
  std::string file;
  std::string clip;   // library clip name (default: the first)
  std::string robot;  // for .npz files; libraries name their robot
  bool clean = false; // library: the clean stream instead of the raw one
  bool three_point = false;
  double rate = 1.0;
  bool loop = false;
  std::string lcm_url;
  std::string channel = "HEFT_VR_FRAME";
};
int VrReplay(const VrReplayCliOptions& options);

struct TeleopModeOptions {
  std::string mode;  // passive | standby | policy | damping | estop
  std::string lcm_url;
  std::string source = "heft teleop mode";
};
// Publishes one mode_request_t (seq = the wall clock in us, so requests
// from separate invocations increase).
int TeleopMode(const TeleopModeOptions& options);

}  // namespace heft::cli

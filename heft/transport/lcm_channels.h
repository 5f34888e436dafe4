// LCM channel names of the teleop deployment (one place, so the gateway,
// the simulated robot, the VR replayer and lcm-spy agree).
#pragma once

namespace heft::lcm_channels {

// heft_lcm::vr_frame_t, VR client -> gateway (~50-90 Hz).
inline constexpr const char* kVrFrame = "HEFT_VR_FRAME";
// heft_lcm::robot_state_t, robot -> gateway (500 Hz).
inline constexpr const char* kRobotState = "HEFT_ROBOT_STATE";
// heft_lcm::robot_command_t, gateway -> robot (sealed with SealCommand).
inline constexpr const char* kRobotCommand = "HEFT_ROBOT_COMMAND";
// heft_lcm::gateway_status_t, gateway -> operators.
inline constexpr const char* kGatewayStatus = "HEFT_GATEWAY_STATUS";
// heft_lcm::mode_request_t, operators -> gateway.
inline constexpr const char* kModeRequest = "HEFT_MODE_REQUEST";
// heft_lcm::sim_truth_t, `heft robot sim` -> metrics (50 Hz).
inline constexpr const char* kSimTruth = "HEFT_SIM_TRUTH";

}  // namespace heft::lcm_channels

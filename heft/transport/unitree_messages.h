// Unitree SDK2's low-level humanoid messages (unitree_hg LowCmd_ and
// LowState_, topics rt/lowcmd and rt/lowstate) as plain structs, with the
// CRC a Unitree robot checks. DDS-free: heft/transport/unitree_dds.h moves
// them over Cyclone with the IDL types of unitree_hg.idl.
//
// The CRC is Unitree's crc32_core: CRC-32 with polynomial 0x04C11DB7, initial
// value 0xFFFFFFFF, no reflection and no final XOR (the CRC-32/MPEG-2
// parameters), fed 32-bit words most significant bit first. The words are
// the message's C struct image as the SDK lays it out (little-endian, each
// member aligned to its size: LowCmd_ 1,004 bytes, LowState_ 2,092), all but
// the last word, which is the crc field itself.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace heft::unitree {

// Motor slots of every unitree_hg message (G1 uses 0-28).
inline constexpr int kMotorSlots = 35;
// Sizes of the C struct images the CRC runs over, in bytes.
inline constexpr size_t kLowCmdImageBytes = 1004;
inline constexpr size_t kLowStateImageBytes = 2092;
// Default topic names of a Unitree humanoid's low-level interface.
inline constexpr const char* kLowCmdTopic = "rt/lowcmd";
inline constexpr const char* kLowStateTopic = "rt/lowstate";
// LowCmd_.mode_pr: how the parallel ankle and waist joints are commanded.
inline constexpr uint8_t kModePr = 0;  // pitch/roll (serial) joint space
inline constexpr uint8_t kModeAb = 1;  // the A/B motors directly
// MotorCmd_.mode: 1 enables a motor, 0 leaves it off.
inline constexpr uint8_t kMotorEnabled = 1;
inline constexpr uint8_t kMotorDisabled = 0;

struct MotorCmd {
  uint8_t mode = 0;
  float q = 0, dq = 0, tau = 0, kp = 0, kd = 0;
  uint32_t reserve = 0;
};

struct LowCmd {
  uint8_t mode_pr = 0;
  uint8_t mode_machine = 0;
  std::array<MotorCmd, kMotorSlots> motor_cmd{};
  std::array<uint32_t, 4> reserve{};
  uint32_t crc = 0;
};

struct ImuState {
  std::array<float, 4> quaternion{};  // w x y z
  std::array<float, 3> gyroscope{};
  std::array<float, 3> accelerometer{};
  std::array<float, 3> rpy{};
  int16_t temperature = 0;
};

struct MotorState {
  uint8_t mode = 0;
  float q = 0, dq = 0, ddq = 0, tau_est = 0;
  std::array<int16_t, 2> temperature{};
  float vol = 0;
  std::array<uint32_t, 2> sensor{};
  uint32_t motorstate = 0;
  std::array<uint32_t, 4> reserve{};
};

struct LowState {
  std::array<uint32_t, 2> version{};
  uint8_t mode_pr = 0;
  uint8_t mode_machine = 0;
  uint32_t tick = 0;
  ImuState imu_state;
  std::array<MotorState, kMotorSlots> motor_state{};
  std::array<uint8_t, 40> wireless_remote{};
  std::array<uint32_t, 4> reserve{};
  uint32_t crc = 0;
};

// Unitree's crc32_core over `count` words.
uint32_t Crc32Core(const uint32_t* words, size_t count);

// The C struct image (padding bytes zero), as little-endian 32-bit words.
std::vector<uint32_t> ImageWords(const LowCmd& cmd);
std::vector<uint32_t> ImageWords(const LowState& state);

// The CRC of the image without its last word (the crc field).
uint32_t ComputeCrc(const LowCmd& cmd);
uint32_t ComputeCrc(const LowState& state);

// Sets crc to ComputeCrc; CrcValid checks it.
void Seal(LowCmd* cmd);
void Seal(LowState* state);
bool CrcValid(const LowCmd& cmd);
bool CrcValid(const LowState& state);

}  // namespace heft::unitree

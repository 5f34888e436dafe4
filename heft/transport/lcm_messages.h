// The heft_lcm message types (lcm/*.lcm): encoding, the robot command's
// CRC, and validation of received messages. The generated structs include
// only <lcm/lcm_coretypes.h>; nothing here needs liblcm.
#pragma once

#include <cstdint>
#include <cstring>
#include <exception>
#include <limits>
#include <string>
#include <vector>

#include <heft_lcm/gateway_status_t.hpp>
#include <heft_lcm/mode_request_t.hpp>
#include <heft_lcm/robot_command_t.hpp>
#include <heft_lcm/robot_state_t.hpp>
#include <heft_lcm/sim_truth_t.hpp>
#include <heft_lcm/vr_frame_t.hpp>

#include "heft/common/error.h"

namespace heft {

// CLOCK_REALTIME in microseconds (the messages' timestamp_us).
int64_t RealtimeNowUs();

// The LCM encoding of `msg` (hash + fields), as lcm-logger stores it.
// Aborts if the message is inconsistent (an array's size differs from its
// count field): such a message cannot be encoded.
template <typename T>
std::vector<uint8_t> EncodeLcm(const T& msg);

// Byte offset of a message's first int32 count field (num_points, ...), or
// -1. DecodeLcm rejects a count < 0 or > the buffer size before the
// generated decoder would try to allocate it.
template <typename T>
struct LcmCountOffset {
  static constexpr int value = -1;
};
template <>
struct LcmCountOffset<heft_lcm::vr_frame_t> {
  static constexpr int value = 8 + 8 + 8 + 1;
};
template <>
struct LcmCountOffset<heft_lcm::robot_state_t> {
  static constexpr int value = 8 + 8 + 8;
};
template <>
struct LcmCountOffset<heft_lcm::robot_command_t> {
  static constexpr int value = 8 + 8 + 8;
};
template <>
struct LcmCountOffset<heft_lcm::sim_truth_t> {
  static constexpr int value = 8 + 8 + 8 + 8 * (3 + 4 + 3 + 3);
};

// Decodes `size` bytes into *out. Returns false (never throws) if the bytes
// are not a complete T: wrong type hash, truncated, a negative or oversized
// count, or trailing bytes.
template <typename T>
bool DecodeLcm(const void* data, size_t size, T* out);

// Sets cmd.crc to the CRC-32 of cmd's encoding with crc = 0. Aborts if the
// command's arrays do not match num_joints (see EncodeLcm).
void SealCommand(heft_lcm::robot_command_t& cmd);

// True if cmd.crc is the CRC-32 SealCommand would set. False (not an abort)
// for a command whose arrays do not match num_joints.
bool CommandCrcValid(const heft_lcm::robot_command_t& cmd);

// Validation of received messages. Each returns "" if the message is valid,
// else one line naming the field, the index and the value, e.g.
// "position[2][1] = 153.2: |value| > 100 m". They check counts against array
// sizes, finiteness, ranges and unit quaternions (norm within 1e-3 of 1,
// or, for vr_frame_t orientations, all zero = none).
std::string ValidateVrFrame(const heft_lcm::vr_frame_t& frame);
std::string ValidateRobotState(const heft_lcm::robot_state_t& state, int num_joints);
// The state and command checks also require num_joints == `num_joints`;
// commands need kp, kd >= 0. The CRC is CommandCrcValid's job, not these.
std::string ValidateRobotCommand(const heft_lcm::robot_command_t& cmd, int num_joints);

// Largest |position| a VR point may have, metres.
inline constexpr double kMaxVrPositionM = 100.0;

// ---- implementation

template <typename T>
std::vector<uint8_t> EncodeLcm(const T& msg) {
  const int size = msg.getEncodedSize();
  std::vector<uint8_t> bytes(static_cast<size_t>(size));
  const int written = msg.encode(bytes.data(), 0, size);
  HEFT_CHECK(written == size, "{}: inconsistent counts and array sizes", T::getTypeName());
  return bytes;
}

template <typename T>
bool DecodeLcm(const void* data, size_t size, T* out) {
  if (size > static_cast<size_t>(std::numeric_limits<int32_t>::max())) return false;
  constexpr int offset = LcmCountOffset<T>::value;
  if (offset >= 0) {
    if (size < static_cast<size_t>(offset) + 4) return false;
    // LCM integers are big-endian.
    const auto* p = static_cast<const uint8_t*>(data) + offset;
    const int32_t count = static_cast<int32_t>((uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) |
                                               (uint32_t{p[2]} << 8) | uint32_t{p[3]});
    if (count < 0 || static_cast<size_t>(count) > size) return false;
  }
  try {
    const int n = out->decode(data, 0, static_cast<int>(size));
    return n == static_cast<int>(size);
  } catch (const std::exception&) {
    return false;  // e.g. a string length the buffer cannot hold
  }
}

}  // namespace heft

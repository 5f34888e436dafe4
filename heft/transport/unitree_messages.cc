#include "heft/transport/unitree_messages.h"

#include <cstring>

#include "heft/common/error.h"

namespace heft::unitree {
namespace {

// Appends values at their natural alignment, little-endian, zero padding:
// the layout a C compiler gives the SDK's structs on x86-64 and aarch64.
class ImageWriter {
 public:
  explicit ImageWriter(size_t size) { bytes_.reserve(size); }
  void U8(uint8_t v) { bytes_.push_back(v); }
  void I16(int16_t v) { Put(static_cast<uint16_t>(v), 2); }
  void U32(uint32_t v) { Put(v, 4); }
  void F32(float v) {
    uint32_t bits;
    std::memcpy(&bits, &v, 4);
    Put(bits, 4);
  }
  void Align(size_t a) {
    while (bytes_.size() % a != 0) bytes_.push_back(0);
  }
  std::vector<uint32_t> Words(size_t expected_bytes) {
    Align(4);
    HEFT_CHECK(bytes_.size() == expected_bytes, "unitree image: {} bytes, expected {}", bytes_.size(),
               expected_bytes);
    std::vector<uint32_t> words(bytes_.size() / 4);
    for (size_t i = 0; i < words.size(); ++i) {
      words[i] = uint32_t{bytes_[4 * i]} | (uint32_t{bytes_[4 * i + 1]} << 8) | (uint32_t{bytes_[4 * i + 2]} << 16) |
                 (uint32_t{bytes_[4 * i + 3]} << 24);
    }
    return words;
  }

 private:
  void Put(uint32_t v, size_t n) {
    Align(n);
    for (size_t i = 0; i < n; ++i) bytes_.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  std::vector<uint8_t> bytes_;
};

}  // namespace

uint32_t Crc32Core(const uint32_t* words, size_t count) {
  uint32_t crc = 0xFFFFFFFFu;
  constexpr uint32_t kPolynomial = 0x04C11DB7u;
  for (size_t i = 0; i < count; ++i) {
    const uint32_t data = words[i];
    for (int bit = 31; bit >= 0; --bit) {
      const bool top = (crc & 0x80000000u) != 0;
      crc <<= 1;
      if (top) crc ^= kPolynomial;
      if ((data >> bit) & 1u) crc ^= kPolynomial;
    }
  }
  return crc;
}

std::vector<uint32_t> ImageWords(const LowCmd& cmd) {
  ImageWriter w(kLowCmdImageBytes);
  w.U8(cmd.mode_pr);
  w.U8(cmd.mode_machine);
  for (const MotorCmd& m : cmd.motor_cmd) {
    w.Align(4);  // MotorCmd_'s alignment (its floats)
    w.U8(m.mode);
    w.F32(m.q);
    w.F32(m.dq);
    w.F32(m.tau);
    w.F32(m.kp);
    w.F32(m.kd);
    w.U32(m.reserve);
  }
  for (uint32_t r : cmd.reserve) w.U32(r);
  w.U32(cmd.crc);
  return w.Words(kLowCmdImageBytes);
}

std::vector<uint32_t> ImageWords(const LowState& state) {
  ImageWriter w(kLowStateImageBytes);
  for (uint32_t v : state.version) w.U32(v);
  w.U8(state.mode_pr);
  w.U8(state.mode_machine);
  w.U32(state.tick);
  const ImuState& imu = state.imu_state;
  for (float v : imu.quaternion) w.F32(v);
  for (float v : imu.gyroscope) w.F32(v);
  for (float v : imu.accelerometer) w.F32(v);
  for (float v : imu.rpy) w.F32(v);
  w.I16(imu.temperature);
  for (const MotorState& m : state.motor_state) {
    w.Align(4);  // IMUState_ and MotorState_ end padded to their alignment
    w.U8(m.mode);
    w.F32(m.q);
    w.F32(m.dq);
    w.F32(m.ddq);
    w.F32(m.tau_est);
    for (int16_t t : m.temperature) w.I16(t);
    w.F32(m.vol);
    for (uint32_t s : m.sensor) w.U32(s);
    w.U32(m.motorstate);
    for (uint32_t r : m.reserve) w.U32(r);
  }
  for (uint8_t b : state.wireless_remote) w.U8(b);
  for (uint32_t r : state.reserve) w.U32(r);
  w.U32(state.crc);
  return w.Words(kLowStateImageBytes);
}

uint32_t ComputeCrc(const LowCmd& cmd) {
  const std::vector<uint32_t> words = ImageWords(cmd);
  return Crc32Core(words.data(), words.size() - 1);
}

uint32_t ComputeCrc(const LowState& state) {
  const std::vector<uint32_t> words = ImageWords(state);
  return Crc32Core(words.data(), words.size() - 1);
}

void Seal(LowCmd* cmd) { cmd->crc = ComputeCrc(*cmd); }
void Seal(LowState* state) { state->crc = ComputeCrc(*state); }
bool CrcValid(const LowCmd& cmd) { return cmd.crc == ComputeCrc(cmd); }
bool CrcValid(const LowState& state) { return state.crc == ComputeCrc(state); }

}  // namespace heft::unitree

#include "heft/transport/lcm_messages.h"

#include <time.h>

#include <cmath>

#include "heft/common/checksum.h"

namespace heft {
namespace {

// A field's name, formatted only when a check on it fails (the checks run
// on every message at 500 Hz): base, then [index] and [index2] when set,
// then " ('label')" when set, then [element] when set, e.g. "q[3]",
// "position[2][1] ('right_hand')", "orientation[0] ('head')[2]".
struct Field {
  const char* base;
  int index = -1, index2 = -1;
  const std::string* label = nullptr;
  int element = -1;

  Field At(int e) const {
    Field f = *this;
    f.element = e;
    return f;
  }
  std::string Name() const {
    std::string name = base;
    if (index >= 0) name += fmt::format("[{}]", index);
    if (index2 >= 0) name += fmt::format("[{}]", index2);
    if (label != nullptr) name += fmt::format(" ('{}')", *label);
    if (element >= 0) name += fmt::format("[{}]", element);
    return name;
  }
};

// Field checks that keep the first failure: each returns true while all
// checks so far passed; after a failure the later checks do nothing.
class Checker {
 public:
  bool ok() const { return error_.empty(); }
  std::string error() const { return error_; }

  bool Fail(const std::string& message) {
    if (ok()) error_ = message;
    return false;
  }
  // An array's size against its count field.
  template <typename V>
  bool Size(const Field& field, const V& v, size_t expected, const char* count_field) {
    if (!ok()) return false;
    if (v.size() != expected) {
      return Fail(fmt::format("{}: {} elements, {} = {}", field.Name(), v.size(), count_field, expected));
    }
    return true;
  }
  // Finite and |x| <= limit.
  bool Value(const Field& field, double x, double limit, const char* unit) {
    if (!ok()) return false;
    if (!std::isfinite(x)) return Fail(fmt::format("{} = {}: not finite", field.Name(), x));
    if (std::abs(x) > limit) return Fail(fmt::format("{} = {}: |value| > {} {}", field.Name(), x, limit, unit));
    return true;
  }
  bool NonNegative(const Field& field, double x, double limit) {
    if (!Value(field, x, limit, "")) return false;
    if (x < 0) return Fail(fmt::format("{} = {}: negative", field.Name(), x));
    return true;
  }
  // A unit quaternion (w x y z); all zero allowed when `zero_ok`.
  template <typename Q>
  bool Quaternion(const Field& field, const Q& q, bool zero_ok) {
    double norm2 = 0;
    for (int i = 0; i < 4; ++i) {
      if (!Value(field.At(i), q[i], 1.01, "")) return false;
      norm2 += static_cast<double>(q[i]) * q[i];
    }
    if (zero_ok && norm2 == 0) return true;
    const double norm = std::sqrt(norm2);
    if (std::abs(norm - 1.0) > 1e-3) {
      return Fail(
          fmt::format("{} = [{}, {}, {}, {}]: norm {:.6f}, expected 1", field.Name(), q[0], q[1], q[2], q[3], norm));
    }
    return true;
  }

 private:
  std::string error_;
};

// Generous physical bounds: they catch garbage, not unusual motions.
constexpr double kMaxJointPosRad = 4 * M_PI;
constexpr double kMaxJointVelRps = 1000.0;
constexpr double kMaxTorqueNm = 10000.0;
constexpr double kMaxGain = 1e5;
constexpr double kMaxGyroRps = 100.0;
constexpr double kMaxAccMps2 = 2000.0;

template <typename V>
bool JointArray(Checker& c, const char* field, const V& v, int n, double limit, const char* unit) {
  if (!c.Size(Field{field}, v, static_cast<size_t>(n), "num_joints")) return false;
  for (int j = 0; j < n; ++j) {
    if (!c.Value(Field{field, j}, v[j], limit, unit)) return false;
  }
  return true;
}

}  // namespace

int64_t RealtimeNowUs() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000 + ts.tv_nsec / 1000;
}

namespace {
bool CommandArraysMatch(const heft_lcm::robot_command_t& cmd) {
  const size_t n = cmd.num_joints < 0 ? 0 : static_cast<size_t>(cmd.num_joints);
  return cmd.num_joints >= 0 && cmd.q_des.size() == n && cmd.dq_des.size() == n && cmd.kp.size() == n &&
         cmd.kd.size() == n && cmd.tau_ff.size() == n;
}

uint32_t CommandCrc(const heft_lcm::robot_command_t& cmd) {
  // crc is the message's last field (lcm/robot_command_t.lcm): the encoding
  // with it zeroed is the encoding with its last 8 bytes zeroed, so the
  // command is not copied.
  std::vector<uint8_t> bytes = EncodeLcm(cmd);
  std::fill(bytes.end() - sizeof(cmd.crc), bytes.end(), uint8_t{0});
  return Crc32(bytes.data(), bytes.size());
}
}  // namespace

void SealCommand(heft_lcm::robot_command_t& cmd) {
  HEFT_CHECK(CommandArraysMatch(cmd), "SealCommand: arrays do not match num_joints = {}", cmd.num_joints);
  cmd.crc = static_cast<int64_t>(CommandCrc(cmd));
}

bool CommandCrcValid(const heft_lcm::robot_command_t& cmd) {
  if (!CommandArraysMatch(cmd)) return false;
  return cmd.crc == static_cast<int64_t>(CommandCrc(cmd));
}

std::string ValidateVrFrame(const heft_lcm::vr_frame_t& frame) {
  Checker c;
  if (frame.source != heft_lcm::vr_frame_t::SOURCE_TRACKERS && frame.source != heft_lcm::vr_frame_t::SOURCE_BODY) {
    c.Fail(fmt::format("source = {}: expected SOURCE_TRACKERS (0) or SOURCE_BODY (1)", int{frame.source}));
  }
  if (frame.num_points <= 0) c.Fail(fmt::format("num_points = {}: expected > 0", frame.num_points));
  const size_t n = frame.num_points > 0 ? static_cast<size_t>(frame.num_points) : 0;
  c.Size(Field{"names"}, frame.names, n, "num_points");
  c.Size(Field{"position"}, frame.position, n, "num_points");
  c.Size(Field{"orientation"}, frame.orientation, n, "num_points");
  for (size_t i = 0; i < n && c.ok(); ++i) {
    if (frame.names[i].empty()) c.Fail(fmt::format("names[{}] is empty", i));
    for (size_t k = 0; k < i && c.ok(); ++k) {
      if (frame.names[k] == frame.names[i]) c.Fail(fmt::format("names[{}] = '{}': duplicate of names[{}]", i, frame.names[i], k));
    }
    const int p = static_cast<int>(i);
    c.Size(Field{"position", p}, frame.position[i], 3, "3");
    c.Size(Field{"orientation", p}, frame.orientation[i], 4, "4");
    for (int a = 0; a < 3 && c.ok(); ++a) {
      c.Value(Field{"position", p, a, &frame.names[i]}, frame.position[i][a], kMaxVrPositionM, "m");
    }
    if (c.ok()) c.Quaternion(Field{"orientation", p, -1, &frame.names[i]}, frame.orientation[i], true);
  }
  return c.error();
}

std::string ValidateRobotState(const heft_lcm::robot_state_t& state, int num_joints) {
  Checker c;
  if (state.num_joints != num_joints) {
    c.Fail(fmt::format("num_joints = {}: expected {}", state.num_joints, num_joints));
  }
  const int n = state.num_joints;
  JointArray(c, "q", state.q, n, kMaxJointPosRad, "rad");
  JointArray(c, "dq", state.dq, n, kMaxJointVelRps, "rad/s");
  JointArray(c, "tau_est", state.tau_est, n, kMaxTorqueNm, "N*m");
  if (c.ok()) c.Quaternion(Field{"imu_quat"}, state.imu_quat, false);
  for (int i = 0; i < 3 && c.ok(); ++i) c.Value(Field{"imu_gyro", i}, state.imu_gyro[i], kMaxGyroRps, "rad/s");
  for (int i = 0; i < 3 && c.ok(); ++i) c.Value(Field{"imu_acc", i}, state.imu_acc[i], kMaxAccMps2, "m/s^2");
  return c.error();
}

std::string ValidateRobotCommand(const heft_lcm::robot_command_t& cmd, int num_joints) {
  Checker c;
  if (cmd.num_joints != num_joints) {
    c.Fail(fmt::format("num_joints = {}: expected {}", cmd.num_joints, num_joints));
  }
  const int n = cmd.num_joints;
  JointArray(c, "q_des", cmd.q_des, n, kMaxJointPosRad, "rad");
  JointArray(c, "dq_des", cmd.dq_des, n, kMaxJointVelRps, "rad/s");
  JointArray(c, "tau_ff", cmd.tau_ff, n, kMaxTorqueNm, "N*m");
  if (c.Size(Field{"kp"}, cmd.kp, static_cast<size_t>(n), "num_joints")) {
    for (int j = 0; j < n && c.ok(); ++j) c.NonNegative(Field{"kp", j}, cmd.kp[j], kMaxGain);
  }
  if (c.Size(Field{"kd"}, cmd.kd, static_cast<size_t>(n), "num_joints")) {
    for (int j = 0; j < n && c.ok(); ++j) c.NonNegative(Field{"kd", j}, cmd.kd[j], kMaxGain);
  }
  return c.error();
}

}  // namespace heft

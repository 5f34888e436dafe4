#include "heft/robot_io/g1_bridge.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "heft/common/error.h"

namespace heft {
namespace {

bool Finite(float v) { return std::isfinite(v); }

template <size_t N>
bool AllFinite(const std::array<float, N>& values) {
  return std::all_of(values.begin(), values.end(), Finite);
}

bool SlotAllZero(const unitree::MotorState& m) {
  return m.mode == 0 && m.q == 0 && m.dq == 0 && m.ddq == 0 && m.tau_est == 0 && m.temperature[0] == 0 &&
         m.temperature[1] == 0 && m.vol == 0 && m.sensor[0] == 0 && m.sensor[1] == 0 && m.motorstate == 0;
}

}  // namespace

void CheckG1MotorOrder(const RobotModel& robot, const std::string& source) {
  const auto& names = robot.joint_names();
  if (names.size() != kG1MotorNames.size()) {
    ThrowError("{}: robot '{}' has {} joints: the G1 bridge drives a 29-DoF G1 (motor slots 0-28)", source,
               robot.name(), names.size());
  }
  for (size_t j = 0; j < names.size(); ++j) {
    if (names[j] != kG1MotorNames[j]) {
      ThrowError("{}: robot '{}' joint {} is '{}': G1 motor slot {} is '{}' (the RobotSpec must list the joints in "
                 "G1's motor index order)",
                 source, robot.name(), j, names[j], j, kG1MotorNames[j]);
    }
  }
}

void ValidateG1BridgeConfig(const config::G1BridgeConfig& c, const std::string& source) {
  if (c.interface().empty()) {
    ThrowError("{}: field interface: empty: name the network interface of the robot's link (the bridge never "
               "picks one; 'lo' for a simulated robot on this machine)",
               source);
  }
  if (c.domain_id() < 0 || c.domain_id() > 232) {
    ThrowError("{}: field domain_id: {}: expected 0..232 (Unitree robots use 0)", source, c.domain_id());
  }
  if (c.mode_pr() != unitree::kModePr && c.mode_pr() != unitree::kModeAb) {
    ThrowError("{}: field mode_pr: {}: expected 0 (PR) or 1 (AB)", source, c.mode_pr());
  }
  auto positive = [&](const char* field, double v) {
    if (!(v > 0) || !std::isfinite(v)) ThrowError("{}: field {}: {}: expected a positive number", source, field, v);
  };
  positive("command_timeout_ms", c.command_timeout_ms());
  positive("state_timeout_ms", c.state_timeout_ms());
  positive("send_hz", c.send_hz());
  if (c.send_hz() > 2000) ThrowError("{}: field send_hz: {}: expected at most 2000", source, c.send_hz());
  if (!(c.damping_kd_scale() > 0) || !std::isfinite(c.damping_kd_scale())) {
    ThrowError("{}: field damping_kd_scale: {}: expected a positive number (damping needs kd > 0)", source,
               c.damping_kd_scale());
  }
  if (c.robot().empty()) ThrowError("{}: field robot: empty", source);
  if (c.lowcmd_topic().empty() || c.lowstate_topic().empty() || c.lowcmd_topic() == c.lowstate_topic()) {
    ThrowError("{}: fields lowcmd_topic '{}' and lowstate_topic '{}': expected two different topic names", source,
               c.lowcmd_topic(), c.lowstate_topic());
  }
}

std::string G1BridgeCounters::Describe() const {
  return fmt::format(
      "commands_received={} commands_accepted={} commands_rejected_crc={} commands_rejected_age={} "
      "commands_rejected_invalid={} commands_rejected_stale={} lowcmd_made={} lowcmd_damping={} watchdog_events={} "
      "state_damping_events={} states_received={} "
      "states_published={} states_rejected_crc={} states_rejected_invalid={} states_rejected_tick={} "
      "states_rejected_motors={} state_timeouts={}",
      commands_received, commands_accepted, commands_rejected_crc, commands_rejected_age, commands_rejected_invalid,
      commands_rejected_stale, lowcmd_made, lowcmd_damping, watchdog_events, state_damping_events, states_received, states_published, states_rejected_crc,
      states_rejected_invalid, states_rejected_tick, states_rejected_motors, state_timeouts);
}

G1Bridge::G1Bridge(std::shared_ptr<const RobotModel> robot, const config::G1BridgeConfig& config)
    : robot_(std::move(robot)), config_(config), nq_(robot_->num_joints()) {
  ValidateG1BridgeConfig(config_, "g1_bridge config");
  CheckG1MotorOrder(*robot_, robot_->spec_path());
}

bool G1Bridge::command_live(int64_t now_ns) const {
  return have_command_ && (now_ns - command_ns_) * 1e-6 <= config_.command_timeout_ms();
}

bool G1Bridge::state_live(int64_t now_ns) const {
  return have_state_ && (now_ns - state_ns_) * 1e-6 <= config_.state_timeout_ms();
}

std::string G1Bridge::OnCommand(const heft_lcm::robot_command_t& cmd, int64_t now_ns, int64_t realtime_us) {
  ++counters_.commands_received;
  if (!CommandCrcValid(cmd)) {
    ++counters_.commands_rejected_crc;
    return fmt::format("command seq {}: bad CRC {}", cmd.seq, cmd.crc);
  }
  // Aged by its stamp (the gateway's CLOCK_REALTIME on this machine): a
  // command that waited in a queue past the time-out is not followed.
  const double age_ms = (realtime_us - cmd.timestamp_us) * 1e-3;
  if (age_ms > config_.command_timeout_ms() || age_ms < -config_.command_timeout_ms()) {
    ++counters_.commands_rejected_age;
    return fmt::format("command seq {}: stamped {:.1f} ms {} (limit {:.0f} ms)", cmd.seq, std::abs(age_ms),
                       age_ms > 0 ? "ago" : "in the future", config_.command_timeout_ms());
  }
  std::string error = ValidateRobotCommand(cmd, nq_);
  for (int j = 0; j < nq_ && error.empty(); ++j) {
    const double q = cmd.q_des[j];
    // A joint with kp = 0 (damping, passive, an e-stop) ignores q_des, which
    // the gateway sets to the measured angle: a joint a little past its
    // range must not get the e-stop refused.
    if (cmd.kp[j] != 0.0f && (q < robot_->joint_lower()[j] || q > robot_->joint_upper()[j])) {
      error = fmt::format("q_des[{}] ({}) = {:.4f}: outside the joint range [{:.4f}, {:.4f}] rad", j,
                          robot_->joint_names()[j], q, robot_->joint_lower()[j], robot_->joint_upper()[j]);
    } else if (std::abs(cmd.tau_ff[j]) > robot_->torque_limit()[j]) {
      error = fmt::format("tau_ff[{}] ({}) = {:.3f}: beyond the torque limit {:.1f} N*m", j,
                          robot_->joint_names()[j], cmd.tau_ff[j], robot_->torque_limit()[j]);
    }
  }
  if (!error.empty()) {
    ++counters_.commands_rejected_invalid;
    return fmt::format("command seq {}: {}", cmd.seq, error);
  }
  // An old or reordered command never replaces a newer live one; after the
  // time-out a lower seq is a restarted gateway.
  if (command_live(now_ns) && cmd.seq <= command_.seq) {
    ++counters_.commands_rejected_stale;
    return fmt::format("command seq {}: not after seq {}", cmd.seq, command_.seq);
  }
  ++counters_.commands_accepted;
  command_ = cmd;
  have_command_ = true;
  // Its 50 ms run from its stamp, not from its arrival: a command that
  // arrives 30 ms old is followed for 20 ms more.
  command_ns_ = now_ns - std::max<int64_t>(0, static_cast<int64_t>(std::llround(age_ms * 1e6)));
  return "";
}

std::string G1Bridge::OnLowState(const unitree::LowState& state, int64_t now_ns, int64_t realtime_us,
                                 heft_lcm::robot_state_t* out) {
  ++counters_.states_received;
  if (!unitree::CrcValid(state)) {
    ++counters_.states_rejected_crc;
    return fmt::format("LowState_ tick {}: bad CRC {:#010x}", state.tick, state.crc);
  }
  const auto& imu = state.imu_state;
  std::string error;
  if (!AllFinite(imu.quaternion) || !AllFinite(imu.gyroscope) || !AllFinite(imu.accelerometer)) {
    error = "imu_state: a non-finite value";
  }
  for (int j = 0; j < unitree::kMotorSlots && error.empty(); ++j) {
    const auto& m = state.motor_state[j];
    if (j < nq_ && !(Finite(m.q) && Finite(m.dq) && Finite(m.tau_est))) {
      error = fmt::format("motor_state[{}] ({}): a non-finite value (q {} dq {} tau_est {})", j,
                          robot_->joint_names()[j], m.q, m.dq, m.tau_est);
    }
  }
  if (!error.empty()) {
    ++counters_.states_rejected_invalid;
    return fmt::format("LowState_ tick {}: {}", state.tick, error);
  }
  if (config_.check_motor_slots()) {
    for (int j = 0; j < unitree::kMotorSlots && error.empty(); ++j) {
      const auto& m = state.motor_state[j];
      if (j < nq_ && m.temperature[0] == 0 && m.temperature[1] == 0 && m.vol == 0) {
        error = fmt::format("motor_state[{}] ({}) reports no temperature and no voltage: not a powered motor of "
                            "the configured {}-motor robot '{}'",
                            j, robot_->joint_names()[j], nq_, robot_->name());
      } else if (j >= nq_ && !SlotAllZero(m)) {
        error = fmt::format("motor_state[{}] reports a motor, but the configured robot '{}' has {} motors (slots "
                            "0-{})",
                            j, robot_->name(), nq_, nq_ - 1);
      }
    }
    if (!error.empty()) {
      ++counters_.states_rejected_motors;
      return fmt::format("LowState_ tick {}: {}", state.tick, error);
    }
  }
  // A tick that does not advance is a stale or repeated state; after a
  // state time-out a lower tick is a restarted robot (the same tick again
  // never is: a frozen robot replaying its last state).
  if (have_state_ && (state.tick == last_tick_ || (state_live(now_ns) && state.tick < last_tick_))) {
    ++counters_.states_rejected_tick;
    return fmt::format("LowState_ tick {}: not after tick {}", state.tick, last_tick_);
  }
  heft_lcm::robot_state_t candidate;
  candidate.tick = state.tick;
  candidate.timestamp_us = realtime_us;
  candidate.num_joints = nq_;
  candidate.q.resize(nq_);
  candidate.dq.resize(nq_);
  candidate.tau_est.resize(nq_);
  for (int j = 0; j < nq_; ++j) {
    candidate.q[j] = state.motor_state[j].q;
    candidate.dq[j] = state.motor_state[j].dq;
    candidate.tau_est[j] = state.motor_state[j].tau_est;
  }
  for (int i = 0; i < 4; ++i) candidate.imu_quat[i] = imu.quaternion[i];
  for (int i = 0; i < 3; ++i) candidate.imu_gyro[i] = imu.gyroscope[i];
  for (int i = 0; i < 3; ++i) candidate.imu_acc[i] = imu.accelerometer[i];
  const std::string invalid = ValidateRobotState(candidate, nq_);
  if (!invalid.empty()) {
    // Finite but out of range (a quaternion that is not unit, ...): it
    // neither reaches the gateway nor counts as a live state here.
    ++counters_.states_rejected_invalid;
    return fmt::format("LowState_ tick {}: {}", state.tick, invalid);
  }
  have_state_ = true;
  state_timed_out_ = false;
  state_ns_ = now_ns;
  last_tick_ = state.tick;
  mode_machine_ = state.mode_machine;
  *out = std::move(candidate);
  ++counters_.states_published;
  return "";
}

void G1Bridge::CheckStateTimeout(int64_t now_ns) {
  if (have_state_ && !state_timed_out_ && !state_live(now_ns)) {
    state_timed_out_ = true;
    ++counters_.state_timeouts;
  }
}

std::optional<unitree::LowCmd> G1Bridge::NextLowCmd(int64_t now_ns) {
  if (!have_command_ || !have_state_) return std::nullopt;
  // The gateway's stale-state rule, repeated: no position command to a
  // robot whose state has stopped.
  const bool command_fresh = command_live(now_ns), state_fresh = state_live(now_ns);
  const bool live = command_fresh && state_fresh;
  if (was_live_ && !command_fresh) ++counters_.watchdog_events;
  if (was_live_ && command_fresh && !state_fresh) ++counters_.state_damping_events;
  was_live_ = live;
  unitree::LowCmd cmd;
  cmd.mode_pr = static_cast<uint8_t>(config_.mode_pr());
  cmd.mode_machine = mode_machine_;
  for (int j = 0; j < nq_; ++j) {
    unitree::MotorCmd& m = cmd.motor_cmd[j];
    m.mode = unitree::kMotorEnabled;
    if (live) {
      m.q = command_.q_des[j];
      m.dq = command_.dq_des[j];
      m.tau = command_.tau_ff[j];
      m.kp = command_.kp[j];
      m.kd = command_.kd[j];
    } else {
      m.q = 0;
      m.dq = 0;
      m.tau = 0;
      m.kp = 0;
      m.kd = static_cast<float>(robot_->kd()[j] * config_.damping_kd_scale());
    }
  }
  // Slots past the robot's stay mode 0 with zero gains (LowCmd's defaults).
  unitree::Seal(&cmd);
  ++counters_.lowcmd_made;
  if (!live) ++counters_.lowcmd_damping;
  return cmd;
}

std::string DescribeLowCmd(const unitree::LowCmd& cmd, int num_joints) {
  std::string s = fmt::format("LowCmd_ mode_pr={} mode_machine={} crc={:#010x}\n", cmd.mode_pr, cmd.mode_machine,
                              cmd.crc);
  for (int j = 0; j < num_joints && j < unitree::kMotorSlots; ++j) {
    const auto& m = cmd.motor_cmd[j];
    s += fmt::format("  motor {:2d} ({}): mode={} q={:.4f} dq={:.4f} kp={:.2f} kd={:.3f} tau={:.3f}\n", j,
                     kG1MotorNames[static_cast<size_t>(j)], m.mode, m.q, m.dq, m.kp, m.kd, m.tau);
  }
  return s;
}

}  // namespace heft

#include "heft/teleop/sim_robot.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/monotonic_clock.h"
#include "heft/common/rate_limited_log.h"
#include "heft/robot/robot_state.h"
#include "heft/transport/lcm_channels.h"
#include "heft/transport/lcm_endpoint.h"
#include "heft/transport/lcm_messages.h"
#include "heft/transport/unitree_messages.h"

namespace heft {
namespace {

// Elastic band gains (per robot kg for the linear part): critically damped
// enough to hold a standing humanoid still under its own PD ramp.
constexpr double kBandKpPerKg = 150.0;   // N/m per kg
constexpr double kBandKdPerKg = 20.0;    // N*s/m per kg
constexpr double kBandKpRot = 2000.0;    // N*m/rad
constexpr double kBandKdRot = 200.0;     // N*m*s/rad

class SimRobot {
 public:
  SimRobot(std::shared_ptr<const RobotModel> robot, const SimRobotOptions& options)
      : robot_(std::move(robot)), options_(options), nq_(robot_->num_joints()), lcm_(options.lcm_url) {
    model_ = mj_copyModel(nullptr, robot_->model());
    model_->opt.timestep = 1.0 / options_.physics_hz;
    data_ = mj_makeData(model_);
    nominal_damping_.assign(model_->dof_damping, model_->dof_damping + model_->nv);
    tau_.assign(nq_, 0.0);
    imu_vel_prev_[0] = imu_vel_prev_[1] = imu_vel_prev_[2] = 0;

    // Standing at the init pose, feet flat.
    const double root_pos[3] = {0, 0, robot_->spec().standing_root_height_m()};
    const double root_quat[4] = {1, 0, 0, 0};
    WriteRobotQpos(*robot_, root_pos, root_quat, robot_->init_pos().data(), data_);
    mj_forward(model_, data_);
    std::copy(root_pos, root_pos + 3, band_pos_);
    std::copy(root_quat, root_quat + 4, band_quat_);
    mj_step1(model_, data_);

    state_.num_joints = nq_;
    state_.q.resize(nq_);
    state_.dq.resize(nq_);
    state_.tau_est.resize(nq_);
    truth_.num_bodies = robot_->num_keypoints();
    truth_.body_pos.assign(truth_.num_bodies, std::vector<double>(3, 0.0));

    if (options_.interface == SimRobotInterface::kUnitree) {
      if (nq_ > unitree::kMotorSlots) {
        ThrowError("robot '{}' has {} joints: a unitree_hg message has {} motor slots", robot_->name(), nq_,
                   unitree::kMotorSlots);
      }
      if (options_.mode_machine < 0 || options_.mode_machine > 255) {
        ThrowError("--mode-machine = {}: expected 0..255", options_.mode_machine);
      }
      unitree_ = std::make_unique<unitree::LowLevelEndpoint>(options_.dds, unitree::LowLevelRole::kRobot);
    } else {
      lcm_.Subscribe<heft_lcm::robot_command_t>(
          lcm_channels::kRobotCommand,
          [this](const std::string&, const heft_lcm::robot_command_t& cmd) { OnCommand(cmd); });
    }
  }

  ~SimRobot() {
    mj_deleteData(data_);
    mj_deleteModel(model_);
  }

  SimRobotSummary Run(const std::atomic<bool>& stop) {
    auto log = GetLogger("robot_sim");
    const double dt = model_->opt.timestep;
    const int64_t dt_ns = static_cast<int64_t>(std::llround(dt * 1e9));
    const int64_t max_steps =
        options_.duration_s > 0 ? static_cast<int64_t>(std::llround(options_.duration_s / dt)) : -1;
    const int64_t gantry_steps = static_cast<int64_t>(std::llround(options_.gantry_s / dt));
    const bool dds = unitree_ != nullptr;
    log->info("{}: {} joints, physics {:.0f} Hz, state on {}, commands on {}, {}; gantry {:.2f} s, "
              "command timeout {:.0f} ms",
              robot_->name(), nq_, options_.physics_hz, dds ? options_.dds.lowstate_topic : lcm_channels::kRobotState,
              dds ? options_.dds.lowcmd_topic : lcm_channels::kRobotCommand,
              dds ? fmt::format("DDS domain {} on {} (unitree_hg), truth on LCM {}", options_.dds.domain_id,
                                options_.dds.interface_name, lcm_.url())
                  : "LCM " + lcm_.url(),
              options_.gantry_s, options_.command_timeout_ms);
    const int64_t wall_start = MonotonicNowNs();
    int64_t schedule_start = wall_start, schedule_step = 0;
    bool damping = true;
    for (int64_t k = 0; (max_steps < 0 || k < max_steps) && !stop.load(); ++k) {
      // Pace to the wall clock: step k starts at schedule_start + k dt.
      const int64_t due = schedule_start + (k - schedule_step) * dt_ns;
      int64_t now = MonotonicNowNs();
      if (now < due) {
        SleepUntilMonotonicNs(due);
        now = MonotonicNowNs();
      } else {
        const double late_ms = (now - due) * 1e-6;
        summary_.max_late_ms = std::max(summary_.max_late_ms, late_ms);
        if (now - due > dt_ns) ++summary_.late_steps;
        if (late_ms > options_.max_lag_ms) {
          ++summary_.resyncs;
          schedule_start = now;
          schedule_step = k;
        }
      }
      now_ns_ = now;

      lcm_.HandleAvailable();
      if (unitree_ != nullptr) TakeLowCmds();
      PublishState(k);
      if (k % options_.truth_every_steps == 0) PublishTruth(k);

      // Watchdog: damping only without a live command.
      const bool live = have_command_ && (now - last_command_ns_) * 1e-6 <= options_.command_timeout_ms;
      if (live && damping) {
        log->info("commands live (seq {}): applying PD commands", command_.seq);
      } else if (!live && !damping && have_command_) {
        ++summary_.watchdog_events;
        log->warn("no valid command for {:.0f} ms: damping only", options_.command_timeout_ms);
      }
      damping = !live;
      if (damping) ++summary_.damping_steps;

      const bool band = k < gantry_steps;
      if (band) ++summary_.gantry_steps;
      if (k == gantry_steps && gantry_steps > 0) log->info("gantry released at {:.2f} s", k * dt);
      ApplyControl(damping, band);
      mj_step2(model_, data_);
      mju_copy(data_->qacc_warmstart, data_->qacc, model_->nv);
      mj_step1(model_, data_);
      ++summary_.steps;
    }
    summary_.sim_time_s = summary_.steps * dt;
    summary_.wall_s = (MonotonicNowNs() - wall_start) * 1e-9;
    summary_.final_base_height_m = data_->qpos[robot_->root_qpos_adr() + 2];
    const LcmEndpointCounters& c = lcm_.counters();
    summary_.dropped_undecodable = c.decode_failures;
    return summary_;
  }

 private:
  // rt/lowcmd: each LowCmd_ checked (CRC, values) and, if valid, applied
  // as a robot_command_t of the robot's slots (no seq: DDS keeps order).
  void TakeLowCmds() {
    lowcmds_.clear();
    unitree_->TakeCommands(&lowcmds_);
    for (const unitree::LowCmd& low : lowcmds_) {
      ++summary_.commands_received;
      if (!unitree::CrcValid(low)) {
        ++summary_.dropped_crc;
        crc_log_.Log(fmt::format("dropped LowCmd_: bad CRC {:#010x}", low.crc), now_ns_);
        continue;
      }
      heft_lcm::robot_command_t cmd{};
      cmd.seq = ++lowcmd_seq_;
      cmd.num_joints = nq_;
      cmd.q_des.resize(nq_);
      cmd.dq_des.resize(nq_);
      cmd.kp.resize(nq_);
      cmd.kd.resize(nq_);
      cmd.tau_ff.resize(nq_);
      bool all_damping = true;
      for (int j = 0; j < nq_; ++j) {
        const unitree::MotorCmd& m = low.motor_cmd[j];
        const bool on = m.mode != unitree::kMotorDisabled;
        cmd.q_des[j] = m.q;
        cmd.dq_des[j] = m.dq;
        cmd.kp[j] = on ? m.kp : 0.0f;
        cmd.kd[j] = on ? m.kd : 0.0f;
        cmd.tau_ff[j] = on ? m.tau : 0.0f;
        all_damping &= cmd.kp[j] == 0.0f;
      }
      const std::string error = ValidateRobotCommand(cmd, nq_);
      if (!error.empty()) {
        ++summary_.dropped_invalid;
        invalid_log_.Log(fmt::format("dropped LowCmd_: {}", error), now_ns_);
        continue;
      }
      if (all_damping) ++summary_.lowcmd_damping;
      // The onset of damping, stamped: an e-stop's arrival at the robot.
      if (all_damping && applied_pd_) {
        GetLogger("robot_sim")->info("damping LowCmd_ applied at realtime_us={} (after a PD one)", RealtimeNowUs());
      }
      applied_pd_ = !all_damping;
      Accept(cmd);
    }
  }

  void Accept(const heft_lcm::robot_command_t& cmd) {
    ++summary_.commands_applied;
    command_ = cmd;
    have_command_ = true;
    last_command_ns_ = now_ns_;
  }

  void OnCommand(const heft_lcm::robot_command_t& cmd) {
    ++summary_.commands_received;
    if (!CommandCrcValid(cmd)) {
      ++summary_.dropped_crc;
      crc_log_.Log(fmt::format("dropped command seq {}: bad CRC {}", cmd.seq, cmd.crc), now_ns_);
      return;
    }
    if (cmd.num_joints != nq_) {
      ++summary_.dropped_num_joints;
      nj_log_.Log(fmt::format("dropped command seq {}: num_joints = {}, expected {}", cmd.seq, cmd.num_joints, nq_),
                  now_ns_);
      return;
    }
    const std::string error = ValidateRobotCommand(cmd, nq_);
    if (!error.empty()) {
      ++summary_.dropped_invalid;
      invalid_log_.Log(fmt::format("dropped command seq {}: {}", cmd.seq, error), now_ns_);
      return;
    }
    // An old or reordered command never replaces a newer one; after the
    // watchdog's time-out a lower seq is a restarted sender.
    const bool live = have_command_ && (now_ns_ - last_command_ns_) * 1e-6 <= options_.command_timeout_ms;
    if (have_command_ && cmd.seq <= command_.seq && live) {
      ++summary_.dropped_stale;
      stale_log_.Log(fmt::format("dropped command seq {}: not after seq {}", cmd.seq, command_.seq), now_ns_);
      return;
    }
    Accept(cmd);
  }

  // tau = clip(kp (q_des - q) + kd (dq_des - dq) + tau_ff) through implicit
  // damping: kd joins the dof damping (implicit under Euler) and kd dq is
  // added back explicitly, so the net torque is the clipped PD torque to
  // first order without explicit-PD instability at high kd (as TrackingEnv).
  void ApplyControl(bool damping, bool band) {
    const auto& qadr = robot_->joint_qpos_adr();
    const auto& dadr = robot_->joint_dof_adr();
    const auto& act = robot_->actuator_ids();
    for (int j = 0; j < nq_; ++j) {
      const double q = data_->qpos[qadr[j]];
      const double dq = data_->qvel[dadr[j]];
      double kp = 0, kd = robot_->kd()[j], q_des = q, dq_des = 0, ff = 0;
      if (!damping) {
        kp = command_.kp[j];
        kd = command_.kd[j];
        q_des = command_.q_des[j];
        dq_des = command_.dq_des[j];
        ff = command_.tau_ff[j];
      }
      const double limit = robot_->torque_limit()[j];
      const double tau = std::clamp(kp * (q_des - q) + kd * (dq_des - dq) + ff, -limit, limit);
      tau_[j] = tau;
      data_->ctrl[act[j]] = tau;
      model_->dof_damping[dadr[j]] = nominal_damping_[dadr[j]] + kd;
      data_->qfrc_applied[dadr[j]] = kd * dq;
    }
    const int root = robot_->root_dof_adr();
    double* f = data_->qfrc_applied + root;
    const double mass = robot_->total_mass();
    // The band's damping is implicit too (the free joint's dof damping): an
    // explicit 200 N*m*s/rad on G1's light pelvis diverges within 0.04 s.
    for (int i = 0; i < 6; ++i) {
      model_->dof_damping[root + i] = nominal_damping_[root + i] + (band ? (i < 3 ? kBandKdPerKg * mass : kBandKdRot) : 0);
    }
    if (!band) {
      std::fill(f, f + 6, 0.0);
      return;
    }
    // Elastic band: a spring-damper on the free joint towards the start pose
    // (linear dofs world frame, angular dofs body frame, as the free joint's
    // velocities, so the dof damping above is the band's damper).
    const double* p = data_->qpos + robot_->root_qpos_adr();
    for (int i = 0; i < 3; ++i) f[i] = kBandKpPerKg * mass * (band_pos_[i] - p[i]);
    double q_inv[4], q_err[4], err[3];
    mju_negQuat(q_inv, p + 3);
    mju_mulQuat(q_err, q_inv, band_quat_);
    if (q_err[0] < 0) mju_scl(q_err, q_err, -1, 4);
    mju_quat2Vel(err, q_err, 1.0);
    for (int i = 0; i < 3; ++i) f[3 + i] = kBandKpRot * err[i];
  }

  void PublishState(int64_t tick) {
    const auto& qadr = robot_->joint_qpos_adr();
    const auto& dadr = robot_->joint_dof_adr();
    state_.tick = tick;
    state_.timestamp_us = RealtimeNowUs();
    for (int j = 0; j < nq_; ++j) {
      state_.q[j] = static_cast<float>(data_->qpos[qadr[j]]);
      state_.dq[j] = static_cast<float>(data_->qvel[dadr[j]]);
      state_.tau_est[j] = static_cast<float>(tau_[j]);
    }
    // IMU site: orientation, body-frame gyro, and specific force
    // R^T (dv/dt - g) from the site's world velocity.
    const int site = robot_->imu_site_id();
    double quat[4], vel_local[6], vel_world[6];
    mju_mat2Quat(quat, data_->site_xmat + 9 * site);
    mj_objectVelocity(model_, data_, mjOBJ_SITE, site, vel_local, 1);
    mj_objectVelocity(model_, data_, mjOBJ_SITE, site, vel_world, 0);
    if (tick == 0) std::copy(vel_world + 3, vel_world + 6, imu_vel_prev_);
    double acc_world[3], acc_local[3];
    for (int i = 0; i < 3; ++i) {
      acc_world[i] = (vel_world[3 + i] - imu_vel_prev_[i]) / model_->opt.timestep - model_->opt.gravity[i];
      imu_vel_prev_[i] = vel_world[3 + i];
    }
    mju_rotVecMatT(acc_local, acc_world, data_->site_xmat + 9 * site);
    for (int i = 0; i < 4; ++i) state_.imu_quat[i] = static_cast<float>(quat[i]);
    for (int i = 0; i < 3; ++i) state_.imu_gyro[i] = static_cast<float>(vel_local[i]);
    for (int i = 0; i < 3; ++i) state_.imu_acc[i] = static_cast<float>(acc_local[i]);
    if (unitree_ != nullptr) {
      PublishLowState(tick);
      return;
    }
    if (lcm_.Publish(lcm_channels::kRobotState, state_)) ++summary_.states_published;
  }

  // The same state as a LowState_: tick in milliseconds of sim time, slot j
  // = joint j, every used motor powered (temperature and voltage set).
  void PublishLowState(int64_t tick) {
    unitree::LowState low;
    low.mode_pr = unitree::kModePr;
    low.mode_machine = static_cast<uint8_t>(options_.mode_machine);
    low.tick = static_cast<uint32_t>(std::llround(tick * model_->opt.timestep * 1000.0));
    for (int i = 0; i < 4; ++i) low.imu_state.quaternion[i] = state_.imu_quat[i];
    for (int i = 0; i < 3; ++i) low.imu_state.gyroscope[i] = state_.imu_gyro[i];
    for (int i = 0; i < 3; ++i) low.imu_state.accelerometer[i] = state_.imu_acc[i];
    double rpy[3];
    const double q[4] = {state_.imu_quat[0], state_.imu_quat[1], state_.imu_quat[2], state_.imu_quat[3]};
    rpy[0] = std::atan2(2 * (q[0] * q[1] + q[2] * q[3]), 1 - 2 * (q[1] * q[1] + q[2] * q[2]));
    rpy[1] = std::asin(std::clamp(2 * (q[0] * q[2] - q[3] * q[1]), -1.0, 1.0));
    rpy[2] = std::atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] * q[2] + q[3] * q[3]));
    for (int i = 0; i < 3; ++i) low.imu_state.rpy[i] = static_cast<float>(rpy[i]);
    low.imu_state.temperature = 40;
    for (int j = 0; j < nq_; ++j) {
      unitree::MotorState& m = low.motor_state[j];
      m.mode = unitree::kMotorEnabled;
      m.q = state_.q[j];
      m.dq = state_.dq[j];
      m.tau_est = state_.tau_est[j];
      m.temperature = {40, 40};
      m.vol = 48.0f;
    }
    unitree::Seal(&low);
    unitree_->Write(low);
    ++summary_.states_published;
  }

  void PublishTruth(int64_t tick) {
    const double* p = data_->qpos + robot_->root_qpos_adr();
    const double* v = data_->qvel + robot_->root_dof_adr();
    truth_.tick = tick;
    truth_.timestamp_us = RealtimeNowUs();
    for (int i = 0; i < 3; ++i) truth_.base_pos[i] = p[i];
    for (int i = 0; i < 4; ++i) truth_.base_quat[i] = p[3 + i];
    for (int i = 0; i < 3; ++i) truth_.base_lin_vel_world[i] = v[i];
    for (int i = 0; i < 3; ++i) truth_.base_ang_vel_body[i] = v[3 + i];
    const auto& bodies = robot_->keypoint_body_ids();
    for (size_t b = 0; b < bodies.size(); ++b) {
      for (int i = 0; i < 3; ++i) truth_.body_pos[b][i] = data_->xpos[3 * bodies[b] + i];
    }
    if (lcm_.Publish(lcm_channels::kSimTruth, truth_)) ++summary_.truth_published;
  }

  std::shared_ptr<const RobotModel> robot_;
  SimRobotOptions options_;
  const int nq_;
  LcmEndpoint lcm_;
  std::unique_ptr<unitree::LowLevelEndpoint> unitree_;
  std::vector<unitree::LowCmd> lowcmds_;
  int64_t lowcmd_seq_ = 0;  // LowCmd_ has no seq: the order DDS delivers
  bool applied_pd_ = false;  // the last applied LowCmd_ had some kp > 0
  mjModel* model_ = nullptr;
  mjData* data_ = nullptr;
  std::vector<double> nominal_damping_, tau_;
  double band_pos_[3] = {}, band_quat_[4] = {1, 0, 0, 0};
  double imu_vel_prev_[3] = {};

  heft_lcm::robot_command_t command_;
  bool have_command_ = false;
  int64_t last_command_ns_ = 0, now_ns_ = 0;
  heft_lcm::robot_state_t state_;
  heft_lcm::sim_truth_t truth_;
  RateLimitedLog crc_log_{"robot_sim"}, nj_log_{"robot_sim"}, invalid_log_{"robot_sim"}, stale_log_{"robot_sim"};
  SimRobotSummary summary_;
};

}  // namespace

std::string SimRobotSummary::Describe() const {
  return fmt::format(
      "steps={} sim_time_s={:.3f} wall_s={:.3f} late_steps={} max_late_ms={:.2f} resyncs={} states_published={} "
      "truth_published={} commands_received={} commands_applied={} dropped_crc={} dropped_num_joints={} "
      "dropped_invalid={} dropped_undecodable={} dropped_stale={} watchdog_events={} damping_steps={} gantry_steps={} "
      "lowcmd_damping={} final_base_height_m={:.4f}",
      steps, sim_time_s, wall_s, late_steps, max_late_ms, resyncs, states_published, truth_published,
      commands_received, commands_applied, dropped_crc, dropped_num_joints, dropped_invalid, dropped_undecodable, dropped_stale,
      watchdog_events, damping_steps, gantry_steps, lowcmd_damping, final_base_height_m);
}

SimRobotSummary RunSimRobot(std::shared_ptr<const RobotModel> robot, const SimRobotOptions& options,
                            const std::atomic<bool>& stop) {
  if (!(options.physics_hz >= 50 && options.physics_hz <= 10000)) {
    ThrowError("physics_hz = {}: expected 50..10000", options.physics_hz);
  }
  if (options.truth_every_steps < 1) ThrowError("truth_every_steps = {}: expected >= 1", options.truth_every_steps);
  if (!(options.command_timeout_ms > 0)) {
    ThrowError("--command-timeout-ms = {}: expected > 0", options.command_timeout_ms);
  }
  if (!(options.gantry_s >= 0)) ThrowError("--gantry-s = {}: expected >= 0", options.gantry_s);
  if (!(options.duration_s >= 0)) ThrowError("--duration = {}: expected >= 0 (0 = until a signal)", options.duration_s);
  SimRobot sim(std::move(robot), options);
  return sim.Run(stop);
}

}  // namespace heft

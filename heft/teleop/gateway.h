// The teleop gateway's logic, free of I/O and clocks: the caller (the LCM
// service, a test, the benchmark) hands it received messages and the time,
// and asks it for one command per control tick.
//
//   VR frame --validate--> online retarget (warm-started IK) --> reference
//   window (one frame per tick; the student's history and future steps) -->
//   student + adapter --> command limits --> sealed robot_command_t
//
// Modes (gateway_status_t constants):
//   PASSIVE  zero gains: the robot is limp (on its gantry). The start mode.
//   STANDBY  a soft ramp (standby_ramp_s) from the pose at entry to the init
//            pose under the standby PD gains, then holding it.
//   POLICY   the student tracks the reference at tick_hz.
//   DAMPING  kp = 0, kd only: the e-stop and fault mode. Latched: it is left
//            only by a PASSIVE request (then STANDBY, then POLICY).
// Requests: STANDBY from PASSIVE or POLICY; POLICY from a finished STANDBY
// with fresh robot state and a reference window full of fresh VR frames;
// PASSIVE from STANDBY or DAMPING (never from POLICY: a walking robot must
// not go limp on one request); DAMPING or estop from anything. Sequence
// numbers are checked per request source. Every transition is logged with
// its cause.
//
// Safety, checked every tick (and on every message):
//   - a VR frame that fails validation (NaN, inf, out of range), is stamped
//     more than future_tolerance_ms ahead of now or more than
//     max_vr_frame_age_ms behind it, or goes backwards in time or seq is
//     rejected and counted (after a gap longer than stale_vr_ms a lower seq
//     is a restarted stream and is accepted);
//   - VR input older than stale_vr_ms: POLICY holds the last reference; if
//     it stays stale for stale_vr_hold_s more, the gateway ramps to STANDBY.
//     After a gap the reference window starts over, and POLICY needs it
//     full of fresh frames again (history and future steps);
//   - robot state older than stale_state_ms (or none): DAMPING from STANDBY
//     or POLICY; a state that fails validation or repeats a tick is
//     rejected and counted (so it does not count as fresh); after a gap
//     longer than stale_state_ms a lower tick is a restarted robot;
//   - guards (STANDBY, POLICY): base tilt > max_tilt_deg, |dq| >
//     max_joint_vel_rps, |gyro| > max_gyro_rps -> DAMPING;
//   - command limits, in this order: kp (q_des - q) within the torque limit,
//     q_des inside the joint range less a margin, and at most
//     max_joint_step_rad from the previous command (from the measured q
//     when standby starts). Range and step always hold; the torque bound
//     holds unless the step limit keeps q_des from following a fast q;
//     tau_ff = 0;
//   - an e-stop or damping request puts the very next command
//     (EmergencyCommand, sent by the service at once) and every one after
//     it in DAMPING, whatever its seq or timestamp;
//   - every command is sealed with its CRC and checked again before it may
//     be sent (CommandSendable).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "heft/env.pb.h"
#include "heft/motion/retarget.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/actor_observation.h"
#include "heft/teleop.pb.h"
#include "heft/transport/lcm_messages.h"

namespace heft {

struct PeerDeployment;
class PeerObservation;

enum class TeleopMode : int8_t { kPassive = 0, kStandby = 1, kPolicy = 2, kDamping = 3 };
const char* TeleopModeName(TeleopMode mode);

// What the gateway runs in POLICY: observation (the student's layout) in,
// action (num_joints, policy units) out.
class TeleopPolicy {
 public:
  virtual ~TeleopPolicy() = default;
  virtual int observation_dim() const = 0;
  virtual void Act(const float* observation, float* action) = 0;
  virtual std::string Describe() const = 0;
  // Brings the weights into cache before a tick (no-op by default).
  virtual void Prefetch() {}
  // PD gains in POLICY: the RobotSpec's (what a student is trained with),
  // or its standby gains (a controller without balance needs the stiffer
  // gains to stand, as the labeler's built-in experts do).
  virtual bool uses_standby_gains() const { return false; }
  // The env config the policy was trained in (its manifest's), if known:
  // the gateway then checks it runs under the same action mapping.
  virtual const config::EnvConfig* trained_env() const { return nullptr; }
  // A peer's policy (heft/sim/peer_observation.h): the gateway builds its
  // observation from the measured state and the reference's current frame,
  // not the student's, and runs its gains and action mapping (q* = offset +
  // scale * a) at its control rate. Null for heft's own policies.
  virtual const PeerDeployment* peer() const { return nullptr; }
};

// "builtin:reference" (the scripted reference follower: actions that put
// q_target on the reference's current joints, read from the observation's
// target_joint_pos block at step 0), a deployable export (student +
// adapter; heft's .policy or ONNX export), or a peer's ONNX policy with its
// deployment from `peer_deploy` (a deploy.yaml) or, when that is empty, its
// metadata. Throws heft::Error naming the file on a bad export, one whose
// observation size or robot differs from `layout`'s, a peer deployment that
// does not fit the robot (heft/sim/peer_observation.h's errors), or a
// `peer_deploy` given for anything but a peer's ONNX.
std::unique_ptr<TeleopPolicy> LoadTeleopPolicy(const std::string& policy, const RobotModel& robot,
                                               const ObsLayout& student_layout, const std::string& peer_deploy = "");

struct TeleopTransition {
  int64_t time_us = 0;
  TeleopMode from = TeleopMode::kPassive, to = TeleopMode::kPassive;
  std::string cause;
};

struct TeleopCounters {
  int64_t ticks = 0;
  int64_t vr_frames = 0, vr_rejected = 0;
  int64_t states = 0, state_rejected = 0;
  int64_t mode_requests = 0, mode_requests_rejected = 0;
  int64_t commands = 0, commands_refused = 0;
  int64_t stale_vr_events = 0, stale_state_events = 0, guard_trips = 0;
  // policy_ticks and the two limit counts: of the latest engagement (they
  // restart when POLICY is entered).
  int64_t policy_ticks = 0, held_reference_ticks = 0;
  // Policy ticks on which a command limit moved some joint's target off the
  // policy's: the torque reach (tau_limit / kp from the measured q), or the
  // per-tick step (max_joint_step_rad). A policy that runs into them often
  // is not running as it trained (TrackingEnv has neither).
  int64_t reach_limited_ticks = 0, step_limited_ticks = 0;
  std::string last_rejection;  // the latest rejected message's reason
};

class TeleopGateway {
 public:
  // `env_config`: the student's training env (observation layout, control
  // rate). Throws heft::Error naming the field on a bad config.
  TeleopGateway(const config::TeleopConfig& config, std::shared_ptr<const RobotModel> robot,
                const config::EnvConfig& env_config, std::unique_ptr<TeleopPolicy> policy);
  ~TeleopGateway();

  // Received messages. `now_us`: the receiver's monotonic clock (every
  // freshness check, ramp and hold runs on it, so a wall-clock step cannot
  // make stale input look fresh); `wall_us`: its CLOCK_REALTIME, against
  // which the senders' timestamps are checked (-1: the same as now_us, for
  // tests on one synthetic clock).
  void OnVrFrame(const heft_lcm::vr_frame_t& frame, int64_t now_us, int64_t wall_us = -1);
  void OnRobotState(const heft_lcm::robot_state_t& state, int64_t now_us);
  // True when it asks for damping (e-stop or a damping request): the
  // caller sends EmergencyCommand at once.
  bool OnModeRequest(const heft_lcm::mode_request_t& request, int64_t now_us, int64_t wall_us = -1);

  // One control tick (now_us monotonic, wall_us as above): safety checks
  // and mode updates, then the command for this tick (sealed). Returns
  // false if there is nothing to send: no robot state yet, or the command
  // failed its own check (counted in commands_refused; a command that fails
  // it is never sent).
  bool Tick(int64_t now_us, heft_lcm::robot_command_t* command, int64_t wall_us = -1);
  // A sealed damping command from the latest state (no tick's work), for an
  // e-stop between ticks. False without a robot state.
  // wall_us (CLOCK_REALTIME; -1 = now_us) stamps the command, as at a Tick.
  bool EmergencyCommand(int64_t now_us, heft_lcm::robot_command_t* command, const std::string& cause = "e-stop",
                        int64_t wall_us = -1);

  heft_lcm::gateway_status_t Status(int64_t now_us) const;
  TeleopMode mode() const { return mode_; }
  int num_joints() const { return nq_; }
  const std::vector<TeleopTransition>& transitions() const { return transitions_; }
  const TeleopCounters& counters() const { return counters_; }
  // Ticks the reference lags the newest VR frame (the future steps' cost).
  int reference_delay_ticks() const { return future_; }
  double tick_s() const { return tick_s_; }
  // One line for the log at start: layout, future steps and their latency.
  std::string Describe() const;
  // Seconds of compute in the last tick, and the most so far.
  double last_tick_compute_s() const { return last_compute_s_; }
  // The policy's Prefetch, in POLICY mode only (RunGateway calls it
  // GatewayRunOptions::prefetch_lead_us before each tick).
  void PrefetchPolicy();

 private:
  struct RefFrame;
  class RefWindow;
  void SetMode(TeleopMode to, const std::string& cause, int64_t now_us);
  void Reject(int64_t* counter, const std::string& why);
  bool StateFresh(int64_t now_us) const;
  bool VrFresh(int64_t now_us) const;
  void RetargetLatest();
  void PushReference();
  // False (counted, nothing to send) if the sealed command fails CommandSendable.
  bool FillCommand(int64_t now_us, int64_t wall_us, heft_lcm::robot_command_t* command);
  void RunPolicy();
  void RunPeerPolicy();
  std::string GuardViolation() const;

  config::TeleopConfig config_;
  std::shared_ptr<const RobotModel> robot_;
  config::EnvConfig env_;
  std::unique_ptr<TeleopPolicy> policy_;
  const int nq_;
  double tick_s_ = 0.02;
  int future_ = 0;

  TeleopMode mode_ = TeleopMode::kPassive;
  std::vector<TeleopTransition> transitions_;
  TeleopCounters counters_;

  // Inputs.
  bool have_state_ = false;
  heft_lcm::robot_state_t state_;
  int64_t state_time_us_ = 0;
  bool have_vr_ = false, vr_pending_ = false;
  heft_lcm::vr_frame_t vr_;
  int64_t vr_time_us_ = 0, vr_stale_since_us_ = -1;
  int fresh_vr_ticks_ = 0;  // consecutive ticks with fresh VR since the last gap
  std::map<std::string, int64_t> last_request_seq_;  // per source

  // Retargeting and the reference window.
  std::unique_ptr<OnlineRetargeter> retargeter_;
  std::vector<TrackerTarget> targets_;
  std::vector<std::pair<std::string, int>> tracker_bodies_;  // VR name -> robot body
  std::unique_ptr<RefWindow> window_;

  // The student's observation.
  ObsLayout layout_;
  ActorOffsets offsets_;
  ProprioHistory history_;
  ActionHistory actions_;
  int boot_steps_ = 0;
  bool history_fill_pending_ = false;
  double heading_offset_ = 0.0;  // robot IMU yaw minus the reference's, at engage
  std::vector<float> obs_, action_;
  // A peer's policy: its observation writer and the reference's joint
  // velocities (finite differences over one tick).
  std::unique_ptr<PeerObservation> peer_obs_;
  std::vector<double> ref_joint_vel_;
  std::vector<double> applied_action_, q_meas_, dq_meas_;

  // Command state.
  std::vector<double> q_des_, last_q_des_, standby_from_;
  bool have_last_q_des_ = false;
  int64_t standby_start_us_ = 0;
  int64_t seq_ = 0;
  double last_compute_s_ = 0, max_compute_s_ = 0;
};

// Why `command`'s CRC does not match its contents ("" if it does).
std::string CommandCrcMismatch(const heft_lcm::robot_command_t& command);

// A command that may go on the wire: its CRC checks out (SealCommand was
// the last thing to touch it) and its values are valid for `num_joints`.
bool CommandSendable(const heft_lcm::robot_command_t& command, int num_joints, std::string* why);

// configs/teleop/<robot>.textproto-style file, checked, with its policy
// and env_config paths resolved against the file's directory. Throws
// heft::Error naming the file and field.
config::TeleopConfig LoadTeleopConfig(const std::string& path);

}  // namespace heft

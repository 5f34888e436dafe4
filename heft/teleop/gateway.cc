#include "heft/teleop/gateway.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <mujoco/mujoco.h>

#include "fmt/format.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/math.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/robot/pd_controller.h"
#include "heft/rl/deployable_policy.h"
#include "heft/rl/onnx_policy.h"
#include "heft/sim/action_map.h"
#include "heft/sim/env_config.h"
#include "heft/sim/peer_observation.h"
#include "heft/teleop/vr_trackers.h"

namespace heft {
namespace {

constexpr const char* kLogger = "teleop";

Quat ImuQuat(const heft_lcm::robot_state_t& s) {
  return Quat(s.imu_quat[0], s.imu_quat[1], s.imu_quat[2], s.imu_quat[3]).normalized();
}

int MinStep(const google::protobuf::RepeatedField<int32_t>& steps) {
  int m = 0;
  for (int s : steps) m = std::min(m, s);
  return m;
}

// The scripted reference follower: q_target = the reference's current
// joints, so action = (q_ref - offset) / scale (inside the action clip;
// heft/sim/action_map.h): zero for RAW_REFERENCE residual actions.
class ReferenceFollower final : public TeleopPolicy {
 public:
  ReferenceFollower(const RobotModel& robot, const ObsLayout& layout)
      : robot_(robot), dim_(layout.dim()), joint_pos_(layout.Get("target_joint_pos").offset) {
    // Block "target_joint_pos" holds the reference steps in layout order;
    // the step-0 entry is the current frame.
    step0_ = -1;
  }
  void SetStepZeroIndex(int index) { step0_ = index; }
  void SetActionConfig(const config::ActionConfig& action) { action_ = action; }
  int observation_dim() const override { return dim_; }
  void Act(const float* obs, float* action) override {
    const int nq = robot_.num_joints();
    const float* q_ref = obs + joint_pos_ + step0_ * nq;
    q_ref_.assign(q_ref, q_ref + nq);
    for (int j = 0; j < nq; ++j) {
      action[j] = static_cast<float>(ActionForJointTarget(action_, robot_, j, q_ref_[j], q_ref_.data()));
    }
  }
  std::string Describe() const override {
    return "builtin:reference (scripted: PD to the reference's joints, standby gains)";
  }
  bool uses_standby_gains() const override { return true; }

 private:
  const RobotModel& robot_;
  int dim_, joint_pos_, step0_;
  config::ActionConfig action_;
  std::vector<double> q_ref_;
};

class DeployableTeleopPolicy final : public TeleopPolicy {
 public:
  DeployableTeleopPolicy(DeployablePolicy policy, std::string path) : policy_(std::move(policy)), path_(std::move(path)) {}
  int observation_dim() const override { return policy_.observation_dim(); }
  void Act(const float* obs, float* action) override { policy_.Act(obs, action); }
  void Prefetch() override { policy_.Prefetch(); }
  const config::EnvConfig* trained_env() const override {
    return policy_.manifest().config().has_env_config() ? &policy_.manifest().config().env_config() : nullptr;
  }
  std::string Describe() const override {
    return fmt::format("{} (student + adapter, {} inputs, latent {}, {} weights, {} kernel)", path_,
                       policy_.observation_dim(), policy_.latent_dim(), PrecisionName(policy_.precision()),
                       GemvKernelName(policy_.kernel()));
  }

 private:
  DeployablePolicy policy_;
  std::string path_;
};

// A peer's ONNX tracking policy (heft/sim/peer_observation.h): the graph
// and its deployment.
class PeerTeleopPolicy final : public TeleopPolicy {
 public:
  PeerTeleopPolicy(DeployablePolicy policy, PeerDeployment deployment, std::string path)
      : policy_(std::move(policy)), d_(std::move(deployment)), path_(std::move(path)) {}
  int observation_dim() const override { return policy_.observation_dim(); }
  void Act(const float* obs, float* action) override { policy_.Act(obs, action); }
  void Prefetch() override { policy_.Prefetch(); }
  const PeerDeployment* peer() const override { return &d_; }
  std::string Describe() const override {
    return fmt::format("{} (a peer's ONNX policy, {} inputs at {:.0f} Hz, deployment from {}, {} kernel)", path_,
                       policy_.observation_dim(), 1.0 / d_.control_dt, d_.source, GemvKernelName(policy_.kernel()));
  }

 private:
  DeployablePolicy policy_;
  PeerDeployment d_;
  std::string path_;
};

std::unique_ptr<TeleopPolicy> LoadPeerTeleopPolicy(const std::string& path, const std::string& peer_deploy,
                                                   const RobotModel& robot) {
  const OnnxMlpPolicy onnx = ReadOnnxPolicy(path);
  if (onnx.latent_dim() > 0) ThrowError("{}: a graph with an adapter is heft's layout, not a peer's", path);
  PeerGraph graph;
  graph.path = path;
  graph.observation_dim = onnx.observation_dim();
  graph.action_dim = onnx.action_dim();
  graph.metadata = onnx.metadata;
  PeerDeployment d = LoadPeerDeployment(peer_deploy, graph, robot);
  return std::make_unique<PeerTeleopPolicy>(DeployablePolicy::FromOnnx(onnx, path, SelectGemvKernel()), std::move(d),
                                            path);
}

}  // namespace

const char* TeleopModeName(TeleopMode mode) {
  switch (mode) {
    case TeleopMode::kPassive:
      return "passive";
    case TeleopMode::kStandby:
      return "standby";
    case TeleopMode::kPolicy:
      return "policy";
    case TeleopMode::kDamping:
      return "damping";
  }
  return "?";
}

std::unique_ptr<TeleopPolicy> LoadTeleopPolicy(const std::string& policy, const RobotModel& robot,
                                               const ObsLayout& layout, const std::string& peer_deploy) {
  const bool peer = IsOnnxPath(policy) && !IsHeftOnnxExport(policy);
  if (!peer_deploy.empty() && !peer) {
    ThrowError("{}: peer_deploy '{}' is for a peer's ONNX policy; {} is {}", policy, peer_deploy, policy,
               IsOnnxPath(policy) ? "heft's ONNX export (it carries its own manifest)" : "not an ONNX file");
  }
  if (policy == "builtin:reference") {
    auto p = std::make_unique<ReferenceFollower>(robot, layout);
    return p;
  }
  if (peer) return LoadPeerTeleopPolicy(policy, peer_deploy, robot);
  DeployablePolicy d = DeployablePolicy::Load(policy);
  if (!d.manifest().robot().empty() && d.manifest().robot() != robot.name()) {
    ThrowError("{}: a policy for robot '{}', the gateway drives '{}'", policy, d.manifest().robot(), robot.name());
  }
  if (!d.manifest().student_layout().empty() && d.manifest().student_layout() != layout.Describe()) {
    ThrowError("{}: the student was trained on observation layout {}, the gateway's env config gives {}", policy,
               d.manifest().student_layout(), layout.Describe());
  }
  if (d.observation_dim() != layout.dim()) {
    ThrowError("{}: the student takes {} inputs, the env config's student layout has {} ({})", policy,
               d.observation_dim(), layout.dim(), layout.Describe());
  }
  if (d.action_dim() != robot.num_joints()) {
    ThrowError("{}: the student outputs {} actions, {} has {} joints", policy, d.action_dim(), robot.name(),
               robot.num_joints());
  }
  return std::make_unique<DeployableTeleopPolicy>(std::move(d), policy);
}

config::TeleopConfig LoadTeleopConfig(const std::string& path) {
  auto c = LoadTextProto<config::TeleopConfig>(path);
  auto positive = [&](const char* field, double v) {
    if (!(v > 0) || !std::isfinite(v)) ThrowError("{}: field {}: {}: expected a positive number", path, field, v);
  };
  if (c.robot() != "g1" && c.robot() != "l7") ThrowError("{}: field robot: '{}': expected g1 or l7", path, c.robot());
  positive("tick_hz", c.tick_hz());
  positive("stale_vr_ms", c.stale_vr_ms());
  positive("stale_state_ms", c.stale_state_ms());
  positive("standby_ramp_s", c.standby_ramp_s());
  positive("max_joint_step_rad", c.max_joint_step_rad());
  positive("max_tilt_deg", c.max_tilt_deg());
  positive("max_joint_vel_rps", c.max_joint_vel_rps());
  positive("max_gyro_rps", c.max_gyro_rps());
  positive("status_hz", c.status_hz());
  if (!(c.stale_vr_hold_s() >= 0)) ThrowError("{}: field stale_vr_hold_s: {}: expected >= 0", path, c.stale_vr_hold_s());
  if (c.max_future_steps() < -1) {
    ThrowError("{}: field max_future_steps: {}: expected -1 (all) or >= 0", path, c.max_future_steps());
  }
  if (c.ik_iterations() < 1) ThrowError("{}: field ik_iterations: {}: expected >= 1", path, c.ik_iterations());
  if (!(c.tracker_scale() > 0)) ThrowError("{}: field tracker_scale: {}: expected > 0", path, c.tracker_scale());
  // File paths in the config are relative to it, as in train configs.
  if (c.policy().empty()) ThrowError("{}: field policy: empty (expected an export or builtin:reference)", path);
  if (c.policy().rfind("builtin:", 0) == 0) {
    if (c.policy() != "builtin:reference") {
      ThrowError("{}: field policy: '{}': expected builtin:reference or an export's path", path, c.policy());
    }
  } else {
    c.set_policy(ResolveRelativeTo(path, c.policy()));
  }
  if (!c.env_config().empty()) c.set_env_config(ResolveRelativeTo(path, c.env_config()));
  if (!c.peer_deploy().empty()) c.set_peer_deploy(ResolveRelativeTo(path, c.peer_deploy()));
  return c;
}

std::string CommandCrcMismatch(const heft_lcm::robot_command_t& command) {
  if (CommandCrcValid(command)) return "";
  return fmt::format("command seq {}: CRC {:#010x} does not match its contents", command.seq,
                     static_cast<uint32_t>(command.crc));
}

bool CommandSendable(const heft_lcm::robot_command_t& command, int num_joints, std::string* why) {
  if (std::string crc = CommandCrcMismatch(command); !crc.empty()) {
    if (why) *why = std::move(crc);
    return false;
  }
  const std::string error = ValidateRobotCommand(command, num_joints);
  if (!error.empty()) {
    if (why) *why = fmt::format("command seq {}: {}", command.seq, error);
    return false;
  }
  return true;
}

// One reference frame on the tick grid.
struct TeleopGateway::RefFrame {
  double root_pos[3] = {0, 0, 0};
  double root_quat[4] = {1, 0, 0, 0};
  std::vector<double> joint_pos;
  int64_t seq = -1;
  int64_t time_us = 0;  // the VR frame's own stamp (a held frame keeps it)
};

// The reference window: one frame per tick, the newest last. "Now" for the
// student is `future` ticks before the newest, so its future steps up to
// `future` are real frames; steps beyond are held at the newest.
class TeleopGateway::RefWindow final : public ReferenceFrames {
 public:
  RefWindow(int capacity, int future, int nq) : frames_(capacity), future_(future) {
    for (auto& f : frames_) f.joint_pos.assign(nq, 0.0);
  }
  RefFrame& Push() {
    head_ = (head_ + 1) % static_cast<int>(frames_.size());
    count_ = std::min(count_ + 1, static_cast<int>(frames_.size()));
    return frames_[head_];
  }
  void Clear() { count_ = 0; }
  int capacity() const { return static_cast<int>(frames_.size()); }
  int count() const { return count_; }
  const RefFrame& Newest() const { return frames_[head_]; }
  // The frame `offset` ticks from "now", clamped to what is held.
  const RefFrame& Frame(int offset) const {
    const int back = std::clamp(future_ - offset, 0, std::max(0, count_ - 1));
    const int n = static_cast<int>(frames_.size());
    return frames_[(head_ - back + n) % n];
  }
  FrameView At(int offset) const override {
    const RefFrame& f = Frame(offset);
    FrameView v;
    v.root_pos = f.root_pos;
    v.root_quat = f.root_quat;
    v.joint_pos = f.joint_pos.data();
    return v;
  }

 private:
  std::vector<RefFrame> frames_;
  int future_;
  int head_ = 0, count_ = 0;
};

TeleopGateway::TeleopGateway(const config::TeleopConfig& config, std::shared_ptr<const RobotModel> robot,
                             const config::EnvConfig& env_config, std::unique_ptr<TeleopPolicy> policy)
    : config_(config), robot_(std::move(robot)), env_(env_config), policy_(std::move(policy)),
      nq_(robot_->num_joints()) {
  tick_s_ = 1.0 / config_.tick_hz();
  const PeerDeployment* peer = policy_->peer();
  if (peer != nullptr) {
    if (std::abs(tick_s_ - peer->control_dt) > 1e-9) {
      ThrowError("teleop config: field tick_hz: {} Hz differs from the peer policy's control rate {} Hz (step_dt {} "
                 "in {})",
                 config_.tick_hz(), 1.0 / peer->control_dt, peer->control_dt, peer->source);
    }
  } else if (std::abs(tick_s_ - env_.control_dt()) > 1e-9) {
    ThrowError("teleop config: field tick_hz: {} Hz differs from the student's control rate {} Hz (env control_dt {})",
               config_.tick_hz(), 1.0 / env_.control_dt(), env_.control_dt());
  }
  const auto layouts = BuildObsLayouts(env_, nq_, robot_->num_keypoints());
  layout_ = layouts.student;
  offsets_ = ActorOffsets::From(layout_);
  const auto& obs = env_.observation();
  if (peer != nullptr) {
    peer_obs_ = std::make_unique<PeerObservation>(robot_, *peer);
    // robot_state_t carries the IMU and the joints; nothing estimates the
    // base's position or linear velocity on the robot PC.
    if (const std::string needs = peer_obs_->TermsNeedingBaseEstimate(); !needs.empty()) {
      ThrowError("teleop: policy {}: observation terms {} read the base's world position or linear velocity, which "
                 "the gateway does not estimate (the robot state carries the IMU and the joints)",
                 policy_->Describe(), needs);
    }
    ref_joint_vel_.assign(nq_, 0.0);
  } else if (policy_->observation_dim() != layout_.dim()) {
    ThrowError("teleop: policy {} takes {} inputs, the student layout has {}", policy_->Describe(),
               policy_->observation_dim(), layout_.dim());
  }
  if (const config::EnvConfig* trained = policy_->trained_env()) {
    CheckActionConfigMatches(trained->action(), env_.action(), "teleop: policy " + policy_->Describe());
  }
  if (auto* follower = dynamic_cast<ReferenceFollower*>(policy_.get())) {
    int index = -1;
    for (int i = 0; i < obs.student_reference_steps_size(); ++i) {
      if (obs.student_reference_steps(i) == 0) index = i;
    }
    if (index < 0) ThrowError("teleop: builtin:reference needs a step 0 in student_reference_steps");
    follower->SetStepZeroIndex(index);
    follower->SetActionConfig(env_.action());
  }
  // A peer's policy sees the current frame (and the one before, for the
  // joint velocities): no future steps, no latency.
  const int max_future = peer != nullptr ? 0 : MaxStep(obs.student_reference_steps());
  future_ = config_.max_future_steps() < 0 ? max_future : std::min(config_.max_future_steps(), max_future);
  const int past = peer != nullptr ? 1 : -MinStep(obs.student_reference_steps());
  window_ = std::make_unique<RefWindow>(future_ + past + 1, future_, nq_);

  history_.Init(MaxStep(obs.proprio_history_steps()), nq_);
  actions_.Init(obs.previous_actions(), nq_);
  boot_steps_ = history_.length() - 1;
  obs_.assign(layout_.dim(), 0.0f);
  action_.assign(nq_, 0.0f);
  applied_action_.assign(nq_, 0.0);
  q_meas_.assign(nq_, 0.0);
  dq_meas_.assign(nq_, 0.0);
  q_des_.assign(nq_, 0.0);
  last_q_des_.assign(nq_, 0.0);
  standby_from_.assign(nq_, 0.0);

  OnlineRetargetOptions ro;
  ro.iterations = config_.ik_iterations();
  ro.damping = config_.ik_damping();
  ro.posture_weight = config_.ik_posture_weight();
  retargeter_ = std::make_unique<OnlineRetargeter>(robot_, ro);
  // VR tracker names -> robot bodies (the rule clips follow too).
  const mjModel* m = robot_->model();
  for (const VrTrackerRule& rule : VrTrackerRules(*robot_)) {
    int id = rule.bodies.empty() ? robot_->root_body_id() : -1;
    for (const auto& name : rule.bodies) {
      if (id < 0) id = mj_name2id(m, mjOBJ_BODY, name.c_str());
    }
    if (id < 0) {
      ThrowError("robot '{}': no body for VR tracker '{}' (looked for {})", robot_->name(), rule.tracker,
                 fmt::join(rule.bodies, ", "));
    }
    tracker_bodies_.emplace_back(rule.tracker, id);
  }
  GetLogger(kLogger)->info("{}", Describe());
}

TeleopGateway::~TeleopGateway() = default;

std::string TeleopGateway::Describe() const {
  return fmt::format("teleop gateway: {} at {:.0f} Hz; policy {}; {} {} inputs; future steps up to {} "
                     "(+{:.0f} ms reference latency); history {} steps; stale VR {} ms (hold {} s), stale state {} ms",
                     robot_->name(), config_.tick_hz(), policy_->Describe(),
                     peer_obs_ ? "peer observation" : "student layout", peer_obs_ ? peer_obs_->dim() : layout_.dim(),
                     future_,
                     future_ * tick_s_ * 1000.0, history_.length() - 1, config_.stale_vr_ms(),
                     config_.stale_vr_hold_s(), config_.stale_state_ms());
}

void TeleopGateway::Reject(int64_t* counter, const std::string& why) {
  ++*counter;
  counters_.last_rejection = why;
  if (*counter <= 20 || *counter % 500 == 0) GetLogger(kLogger)->warn("rejected: {} ({} so far)", why, *counter);
}

void TeleopGateway::SetMode(TeleopMode to, const std::string& cause, int64_t now_us) {
  if (to == mode_) return;
  transitions_.push_back(TeleopTransition{now_us, mode_, to, cause});
  GetLogger(kLogger)->info("mode {} -> {}: {}", TeleopModeName(mode_), TeleopModeName(to), cause);
  const TeleopMode from = mode_;
  mode_ = to;
  if (to == TeleopMode::kStandby) {
    // Ramp from where the robot is (or from the last command when coming
    // out of POLICY, which is where the joints are headed).
    for (int j = 0; j < nq_; ++j) {
      standby_from_[j] = from == TeleopMode::kPolicy && have_last_q_des_ ? last_q_des_[j] : state_.q[j];
    }
    if (from != TeleopMode::kPolicy) {
      // The first standby command steps from where the robot is.
      std::copy(state_.q.begin(), state_.q.end(), last_q_des_.begin());
      have_last_q_des_ = true;
    }
    standby_start_us_ = now_us;
  }
  if (to == TeleopMode::kPolicy) {
    // A fresh episode for the student: at its first tick the history is
    // padded with that tick's state (as training's reset fills it with the
    // first frame; the boot indicator marks the padding), no previous actions.
    history_fill_pending_ = true;
    actions_.Clear();
    counters_.policy_ticks = counters_.reach_limited_ticks = counters_.step_limited_ticks = 0;
  }
}

bool TeleopGateway::StateFresh(int64_t now_us) const {
  return have_state_ && now_us - state_time_us_ <= config_.stale_state_ms() * 1000.0;
}

bool TeleopGateway::VrFresh(int64_t now_us) const {
  return have_vr_ && now_us - vr_time_us_ <= config_.stale_vr_ms() * 1000.0;
}

void TeleopGateway::OnVrFrame(const heft_lcm::vr_frame_t& frame, int64_t now_us, int64_t wall_us) {
  if (wall_us < 0) wall_us = now_us;
  const std::string error = ValidateVrFrame(frame);
  if (!error.empty()) return Reject(&counters_.vr_rejected, "VR frame seq " + std::to_string(frame.seq) + ": " + error);
  if (frame.source != heft_lcm::vr_frame_t::SOURCE_TRACKERS) {
    return Reject(&counters_.vr_rejected,
                  fmt::format("VR frame seq {}: source {} (a full-body joint set) is not supported by this gateway; "
                              "send SOURCE_TRACKERS (0)",
                              frame.seq, int{frame.source}));
  }
  if (frame.timestamp_us > wall_us + config_.future_tolerance_ms() * 1000.0) {
    return Reject(&counters_.vr_rejected,
                  fmt::format("VR frame seq {}: timestamp {} us is {:.1f} ms in the future", frame.seq,
                              frame.timestamp_us, (frame.timestamp_us - wall_us) / 1000.0));
  }
  if (config_.max_vr_frame_age_ms() > 0 && frame.timestamp_us < wall_us - config_.max_vr_frame_age_ms() * 1000.0) {
    return Reject(&counters_.vr_rejected,
                  fmt::format("VR frame seq {}: {:.1f} ms old on arrival (limit {} ms)", frame.seq,
                              (wall_us - frame.timestamp_us) / 1000.0, config_.max_vr_frame_age_ms()));
  }
  const bool gap = !VrFresh(now_us);
  if (have_vr_ && (frame.timestamp_us <= vr_.timestamp_us || frame.seq <= vr_.seq)) {
    // After a gap a lower seq (with a newer timestamp) is a restarted stream.
    const bool restarted = gap && frame.timestamp_us > vr_.timestamp_us;
    if (!restarted) {
      return Reject(&counters_.vr_rejected,
                    fmt::format("VR frame seq {} at {} us goes backwards (last accepted: seq {} at {} us)", frame.seq,
                                frame.timestamp_us, vr_.seq, vr_.timestamp_us));
    }
    GetLogger(kLogger)->info("VR stream restarted: seq {} after seq {}", frame.seq, vr_.seq);
  }
  bool has_head_and_hands = true;
  for (const char* needed : {kVrHead, kVrLeftHand, kVrRightHand}) {
    has_head_and_hands &= std::find(frame.names.begin(), frame.names.end(), needed) != frame.names.end();
  }
  if (!has_head_and_hands) {
    return Reject(&counters_.vr_rejected,
                  fmt::format("VR frame seq {}: needs trackers head, left_hand and right_hand", frame.seq));
  }
  vr_ = frame;
  have_vr_ = vr_pending_ = true;
  vr_time_us_ = now_us;
  ++counters_.vr_frames;
}

void TeleopGateway::OnRobotState(const heft_lcm::robot_state_t& state, int64_t now_us) {
  const std::string error = ValidateRobotState(state, nq_);
  if (!error.empty()) {
    return Reject(&counters_.state_rejected, "robot state tick " + std::to_string(state.tick) + ": " + error);
  }
  if (have_state_ && state.tick <= state_.tick) {
    // After a gap a lower tick is a restarted robot (or bridge).
    if (StateFresh(now_us)) {
      return Reject(&counters_.state_rejected,
                    fmt::format("robot state tick {} is not after tick {}", state.tick, state_.tick));
    }
    GetLogger(kLogger)->info("robot state restarted: tick {} after tick {}", state.tick, state_.tick);
  }
  state_ = state;
  have_state_ = true;
  state_time_us_ = now_us;
  ++counters_.states;
}

bool TeleopGateway::OnModeRequest(const heft_lcm::mode_request_t& r, int64_t now_us, int64_t wall_us) {
  if (wall_us < 0) wall_us = now_us;
  ++counters_.mode_requests;
  const std::string who = r.source.empty() ? "an operator" : r.source;
  if (r.estop || r.mode == heft_lcm::mode_request_t::DAMPING) {
    // Honored whatever its seq or timestamp: safety never waits on a check.
    SetMode(TeleopMode::kDamping, (r.estop ? "e-stop from " : "damping requested by ") + who, now_us);
    return true;
  }
  if (r.mode < 0 || r.mode > 3) {
    Reject(&counters_.mode_requests_rejected, fmt::format("mode request seq {}: mode {} is not 0..3", r.seq, int{r.mode}));
    return false;
  }
  auto last = last_request_seq_.find(who);
  if (last != last_request_seq_.end() && r.seq <= last->second) {
    Reject(&counters_.mode_requests_rejected,
           fmt::format("mode request seq {} from {}: not after its seq {} (replayed or reordered)", r.seq, who,
                       last->second));
    return false;
  }
  const double age_s = (wall_us - r.timestamp_us) / 1e6;
  if (age_s > config_.max_mode_request_age_s() || age_s < -config_.future_tolerance_ms() / 1000.0) {
    Reject(&counters_.mode_requests_rejected,
           fmt::format("mode request seq {}: timestamp {:.3f} s from now (limit {} s)", r.seq, -age_s,
                       config_.max_mode_request_age_s()));
    return false;
  }
  last_request_seq_[who] = r.seq;
  const auto to = static_cast<TeleopMode>(r.mode);
  std::string refusal;
  const int window_frames = window_->capacity();
  if (to == TeleopMode::kPassive) {
    if (mode_ == TeleopMode::kPolicy) {
      refusal = "not from policy (request standby or damping first)";
    } else {
      SetMode(to, "passive requested by " + who, now_us);
      return false;
    }
  } else if (mode_ == TeleopMode::kDamping) {
    refusal = "damping is latched: request passive first";
  } else if (!StateFresh(now_us)) {
    refusal = "no fresh robot state";
  } else if (to == TeleopMode::kStandby) {
    SetMode(to, "standby requested by " + who, now_us);
    return false;
  } else if (mode_ != TeleopMode::kStandby && mode_ != TeleopMode::kPolicy) {
    refusal = "policy starts from standby";
  } else if (mode_ == TeleopMode::kStandby && (now_us - standby_start_us_) < config_.standby_ramp_s() * 1e6) {
    refusal = "the standby ramp has not finished";
  } else if (!VrFresh(now_us)) {
    refusal = "no fresh VR frames";
  } else if (fresh_vr_ticks_ < window_frames) {
    refusal = fmt::format("the reference window holds {} fresh frames of {} (history and future steps)",
                          fresh_vr_ticks_, window_frames);
  } else {
    SetMode(to, "policy requested by " + who, now_us);
    return false;
  }
  Reject(&counters_.mode_requests_rejected,
         fmt::format("mode request seq {} for {} from {} refused in {}: {}", r.seq, TeleopModeName(to), who,
                     TeleopModeName(mode_), refusal));
  return false;
}

void TeleopGateway::RetargetLatest() {
  // Tracker positions scaled about the pelvis tracker; without one, about
  // the point on the floor below the head (heights scale from the floor).
  const int n = vr_.num_points;
  int anchor = -1, head = -1;
  for (int i = 0; i < n; ++i) {
    if (vr_.names[i] == kVrPelvis) anchor = i;
    if (vr_.names[i] == kVrHead) head = i;
  }
  double origin[3] = {0, 0, 0};
  if (anchor >= 0) {
    for (int c = 0; c < 3; ++c) origin[c] = vr_.position[anchor][c];
  } else if (head >= 0) {
    origin[0] = vr_.position[head][0];
    origin[1] = vr_.position[head][1];
  }
  targets_.clear();
  for (int i = 0; i < n; ++i) {
    int body_id = -1;
    for (const auto& [name, b] : tracker_bodies_) {
      if (name == vr_.names[i]) body_id = b;
    }
    if (body_id < 0) continue;  // trackers the robot has no body for
    TrackerTarget t;
    t.body = body_id;
    for (int c = 0; c < 3; ++c) t.pos[c] = origin[c] + config_.tracker_scale() * (vr_.position[i][c] - origin[c]);
    const auto& q = vr_.orientation[i];
    t.has_orientation = q[0] != 0 || q[1] != 0 || q[2] != 0 || q[3] != 0;
    for (int c = 0; c < 4; ++c) t.quat[c] = q[c];
    const bool pelvis = body_id == robot_->root_body_id();
    t.position_weight = config_.ik_position_weight() * (pelvis ? config_.ik_pelvis_weight() : 1.0);
    t.orientation_weight = config_.ik_orientation_weight() * (pelvis ? config_.ik_pelvis_weight() : 1.0);
    targets_.push_back(t);
  }
  retargeter_->Solve(targets_);
}

void TeleopGateway::PushReference() {
  // One frame per tick: the newest VR frame retargeted (once), or the
  // previous frame again while none arrives (holding the last reference).
  if (!have_vr_) return;
  const bool fresh = vr_pending_;
  if (fresh) RetargetLatest();
  if (!fresh && window_->count() > 0) {
    // The old newest slot stays valid after Push (the ring only advances);
    // assignment reuses the slot's joint vector, so no allocation per tick.
    const RefFrame& last = window_->Newest();
    RefFrame& f = window_->Push();
    f = last;
    return;
  }
  RefFrame& f = window_->Push();
  std::copy(retargeter_->root_pos(), retargeter_->root_pos() + 3, f.root_pos);
  std::copy(retargeter_->root_quat(), retargeter_->root_quat() + 4, f.root_quat);
  std::copy(retargeter_->joint_pos(), retargeter_->joint_pos() + nq_, f.joint_pos.begin());
  f.seq = vr_.seq;
  f.time_us = vr_.timestamp_us;
  vr_pending_ = false;
}

std::string TeleopGateway::GuardViolation() const {
  const Vec3 g = ProjectedGravity(ImuQuat(state_));
  const double tilt_deg = std::acos(std::clamp(-g.z(), -1.0, 1.0)) * 180.0 / M_PI;
  if (tilt_deg > config_.max_tilt_deg()) {
    return fmt::format("base tilt {:.1f} deg > {} deg", tilt_deg, config_.max_tilt_deg());
  }
  for (int c = 0; c < 3; ++c) {
    if (std::abs(state_.imu_gyro[c]) > config_.max_gyro_rps()) {
      return fmt::format("gyro[{}] {:.2f} rad/s > {} rad/s", c, state_.imu_gyro[c], config_.max_gyro_rps());
    }
  }
  for (int j = 0; j < nq_; ++j) {
    if (std::abs(state_.dq[j]) > config_.max_joint_vel_rps()) {
      return fmt::format("joint {} ({}) velocity {:.2f} rad/s > {} rad/s", j, robot_->joint_names()[j], state_.dq[j],
                         config_.max_joint_vel_rps());
    }
  }
  return "";
}

void TeleopGateway::RunPolicy() {
  // The student's observation exactly as training builds it
  // (heft/sim/actor_observation.h): the measured state into the history,
  // then reference and proprio blocks.
  const Quat q = ImuQuat(state_);
  const Vec3 g = ProjectedGravity(q);
  double gyro[3], grav[3];
  for (int c = 0; c < 3; ++c) gyro[c] = state_.imu_gyro[c], grav[c] = g[c];
  std::copy(state_.q.begin(), state_.q.end(), q_meas_.begin());
  std::copy(state_.dq.begin(), state_.dq.end(), dq_meas_.begin());
  if (history_fill_pending_) {
    history_.Fill(gyro, grav, q_meas_.data(), dq_meas_.data());
    history_fill_pending_ = false;
    // The robot's IMU yaw and the VR world's headings are unrelated on
    // hardware; training starts every episode with the robot facing the
    // reference (reference-state init). Align them once, at engage.
    heading_offset_ = config_.align_heading_at_engage()
                          ? Yaw(q) - Yaw(QuatFromWxyz(window_->Frame(0).root_quat))
                          : 0.0;
    if (heading_offset_ != 0.0) {
      GetLogger(kLogger)->info("heading aligned at engage: robot yaw - reference yaw = {:.1f} deg",
                               heading_offset_ * 180.0 / M_PI);
    }
    if (peer_obs_) peer_obs_->Reset();
  } else {
    history_.Push(gyro, grav, q_meas_.data(), dq_meas_.data());
  }
  if (peer_obs_) {
    RunPeerPolicy();
    return;
  }
  if (offsets_.boot >= 0) obs_[offsets_.boot] = counters_.policy_ticks < boot_steps_ ? 1.0f : 0.0f;
  // The robot's orientation in the reference's frame (heading aligned).
  const Quat aligned = YawQuat(-heading_offset_) * q;
  double root_quat[4] = {aligned.w(), aligned.x(), aligned.y(), aligned.z()};
  WriteReferenceObservation(*window_, env_.observation().student_reference_steps(), offsets_.ref, root_quat,
                            history_.Frame(0) + 6, nq_, obs_.data());
  WriteProprioObservation(history_, actions_, env_.observation().proprio_history_steps(), offsets_, obs_.data());
  policy_->Act(obs_.data(), action_.data());
  // The raw reference's current joints: the offset of RAW_REFERENCE actions,
  // as in training (heft/sim/action_map.h).
  const double* q_ref_raw = window_->Frame(0).joint_pos.data();
  for (int j = 0; j < nq_; ++j) {
    const double a = std::isfinite(action_[j]) ? static_cast<double>(action_[j]) : 0.0;
    applied_action_[j] = a;
    q_des_[j] = JointTargetForAction(env_.action(), *robot_, j, a, q_ref_raw);
  }
  actions_.Push(applied_action_.data());
  ++counters_.policy_ticks;
}

void TeleopGateway::RunPeerPolicy() {
  // The peer's observation from the measured IMU, gyro and joints, the
  // robot's orientation in the reference's frame (heading aligned at
  // engage, as for the student), and the reference's current frame with its
  // joint velocities: a backward difference to the previous tick's frame
  // over the time between their VR stamps (a rig at another rate than the
  // tick, or a frame held across a dropout, is divided by the time that
  // really passed; the same frame held again: zero). heft eval reads the
  // clip's central differences instead; a live stream has no next frame.
  const Quat aligned = YawQuat(-heading_offset_) * ImuQuat(state_);
  const double root_quat[4] = {aligned.w(), aligned.x(), aligned.y(), aligned.z()};
  const double gyro[3] = {state_.imu_gyro[0], state_.imu_gyro[1], state_.imu_gyro[2]};
  PeerState s;
  s.root_quat = root_quat;
  s.root_ang_vel = gyro;
  s.joint_pos = q_meas_.data();
  s.joint_vel = dq_meas_.data();
  const RefFrame& now = window_->Frame(0);
  const RefFrame& before = window_->Frame(-1);
  const double dt = (now.time_us - before.time_us) * 1e-6;
  for (int j = 0; j < nq_; ++j) {
    ref_joint_vel_[j] = now.seq != before.seq && dt > 0 ? (now.joint_pos[j] - before.joint_pos[j]) / dt : 0.0;
  }
  FrameView ref = window_->At(0);
  ref.joint_vel = ref_joint_vel_.data();
  policy_->Act(peer_obs_->Build(s, ref), action_.data());
  const PeerDeployment& d = peer_obs_->deployment();
  for (int j = 0; j < nq_; ++j) {
    if (!std::isfinite(action_[j])) action_[j] = 0.0f;
    applied_action_[j] = action_[j];
    q_des_[j] = d.JointTarget(j, action_[j]);
  }
  peer_obs_->SetLastAction(action_.data());
  actions_.Push(applied_action_.data());
  ++counters_.policy_ticks;
}

bool TeleopGateway::FillCommand(int64_t now_us, int64_t wall_us, heft_lcm::robot_command_t* cmd) {
  cmd->num_joints = nq_;
  for (auto* v : {&cmd->q_des, &cmd->dq_des, &cmd->kp, &cmd->kd, &cmd->tau_ff}) v->assign(nq_, 0.0f);
  const auto& spec = robot_->spec();
  const bool limited = mode_ == TeleopMode::kStandby || mode_ == TeleopMode::kPolicy;
  bool reach_limited = false, step_limited = false;
  for (int j = 0; j < nq_; ++j) {
    double kp = 0, kd = 0, target = state_.q[j];
    switch (mode_) {
      case TeleopMode::kPassive:
        break;
      case TeleopMode::kDamping:
        kd = robot_->kd()[j] * config_.damping_kd_scale();
        break;
      case TeleopMode::kStandby: {
        const double s = std::clamp((now_us - standby_start_us_) / (config_.standby_ramp_s() * 1e6), 0.0, 1.0);
        const double w = s * s * (3 - 2 * s);  // smoothstep: no jerk at either end
        target = standby_from_[j] + w * (robot_->init_pos()[j] - standby_from_[j]);
        kp = robot_->kp()[j] * spec.standby_kp_scale();
        kd = robot_->kd()[j] * spec.standby_kd_scale();
        break;
      }
      case TeleopMode::kPolicy: {
        const bool stiff = policy_->uses_standby_gains();
        target = q_des_[j];
        if (peer_obs_) {
          kp = peer_obs_->deployment().stiffness[j];
          kd = peer_obs_->deployment().damping[j];
        } else {
          kp = robot_->kp()[j] * (stiff ? spec.standby_kp_scale() : 1.0);
          kd = robot_->kd()[j] * (stiff ? spec.standby_kd_scale() : 1.0);
        }
        break;
      }
    }
    if (limited) {
      // The torque kp (q_des - q) may ask for, the joint range less a
      // margin, then a per-tick step from the last command (last, so range
      // and step always hold).
      if (kp > 0) {
        const double reach = robot_->torque_limit()[j] / kp;
        const double within = std::clamp(target, state_.q[j] - reach, state_.q[j] + reach);
        reach_limited |= within != target;
        target = within;
      }
      const double margin = config_.joint_limit_margin_rad();
      target = std::clamp(target, robot_->joint_lower()[j] + margin, robot_->joint_upper()[j] - margin);
      if (have_last_q_des_) {
        const double step = config_.max_joint_step_rad();
        const double within = std::clamp(target, last_q_des_[j] - step, last_q_des_[j] + step);
        step_limited |= within != target;
        target = within;
      }
    }
    cmd->q_des[j] = static_cast<float>(target);
    cmd->kp[j] = static_cast<float>(kp);
    cmd->kd[j] = static_cast<float>(kd);
    last_q_des_[j] = target;
  }
  if (!limited) have_last_q_des_ = false;
  if (mode_ == TeleopMode::kPolicy) {
    counters_.reach_limited_ticks += reach_limited ? 1 : 0;
    counters_.step_limited_ticks += step_limited ? 1 : 0;
  }
  cmd->seq = ++seq_;
  // The sender's CLOCK_REALTIME (robot_command_t.lcm): a bridge on the same
  // machine ages the command by it.
  cmd->timestamp_us = wall_us < 0 ? now_us : wall_us;
  SealCommand(*cmd);
  std::string why;
  if (!CommandSendable(*cmd, nq_, &why)) {
    Reject(&counters_.commands_refused, why + " (not sent)");
    return false;
  }
  ++counters_.commands;
  return true;
}

void TeleopGateway::PrefetchPolicy() {
  if (mode_ == TeleopMode::kPolicy) policy_->Prefetch();
}

bool TeleopGateway::Tick(int64_t now_us, heft_lcm::robot_command_t* cmd, int64_t wall_us) {
  // wall_us stamps the command (FillCommand); no sender timestamps to check.
  const auto t0 = std::chrono::steady_clock::now();
  ++counters_.ticks;
  if (!have_state_) return false;
  const bool active = mode_ == TeleopMode::kStandby || mode_ == TeleopMode::kPolicy;
  // Robot state first: without it nothing else can be trusted.
  if (active && !StateFresh(now_us)) {
    ++counters_.stale_state_events;
    SetMode(TeleopMode::kDamping,
            fmt::format("stale robot state: {:.1f} ms old > {} ms", (now_us - state_time_us_) / 1000.0,
                        config_.stale_state_ms()),
            now_us);
  } else if (active) {
    const std::string guard = GuardViolation();
    if (!guard.empty()) {
      ++counters_.guard_trips;
      SetMode(TeleopMode::kDamping, "guard: " + guard, now_us);
    }
  }
  // VR: hold, then standby. After a gap the window starts over, so the
  // student never sees held frames stitched to a new pose.
  if (VrFresh(now_us)) {
    vr_stale_since_us_ = -1;
    if (fresh_vr_ticks_ == 0 && mode_ != TeleopMode::kPolicy) window_->Clear();
    ++fresh_vr_ticks_;
  } else {
    fresh_vr_ticks_ = 0;
  }
  if (!VrFresh(now_us) && mode_ == TeleopMode::kPolicy) {
    if (vr_stale_since_us_ < 0) {
      vr_stale_since_us_ = now_us;
      ++counters_.stale_vr_events;
      GetLogger(kLogger)->warn("stale VR input ({:.1f} ms since the last frame): holding the last reference",
                               have_vr_ ? (now_us - vr_time_us_) / 1000.0 : -1.0);
    }
    if (now_us - vr_stale_since_us_ > config_.stale_vr_hold_s() * 1e6) {
      SetMode(TeleopMode::kStandby,
              fmt::format("stale VR input: none for {:.0f} ms (held the last reference {} s)",
                          (now_us - vr_time_us_) / 1000.0, config_.stale_vr_hold_s()),
              now_us);
    }
  }
  PushReference();
  if (mode_ == TeleopMode::kPolicy) {
    if (vr_stale_since_us_ >= 0) ++counters_.held_reference_ticks;
    RunPolicy();
  }
  const bool sendable = FillCommand(now_us, wall_us, cmd);
  last_compute_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  max_compute_s_ = std::max(max_compute_s_, last_compute_s_);
  return sendable;
}

bool TeleopGateway::EmergencyCommand(int64_t now_us, heft_lcm::robot_command_t* cmd, const std::string& cause,
                                     int64_t wall_us) {
  if (!have_state_) return false;
  SetMode(TeleopMode::kDamping, cause, now_us);
  return FillCommand(now_us, wall_us, cmd);
}

heft_lcm::gateway_status_t TeleopGateway::Status(int64_t now_us) const {
  heft_lcm::gateway_status_t s;
  s.timestamp_us = now_us;
  s.tick = counters_.ticks;
  s.mode = static_cast<int8_t>(mode_);
  s.mode_cause = transitions_.empty() ? "start" : transitions_.back().cause;
  s.vr_frames = counters_.vr_frames;
  s.vr_rejected = counters_.vr_rejected;
  s.state_rejected = counters_.state_rejected;
  s.commands_sent = counters_.commands;
  s.stale_vr_events = counters_.stale_vr_events;
  s.stale_state_events = counters_.stale_state_events;
  s.compute_us_last = static_cast<float>(last_compute_s_ * 1e6);
  s.compute_us_max = static_cast<float>(max_compute_s_ * 1e6);
  s.reference_latency_ms = static_cast<float>(future_ * tick_s_ * 1000.0);
  s.reference_seq = window_->count() > 0 ? window_->Frame(0).seq : -1;
  s.mode_requests_rejected = counters_.mode_requests_rejected;
  s.commands_refused = counters_.commands_refused;
  s.guard_trips = counters_.guard_trips;
  return s;
}

}  // namespace heft

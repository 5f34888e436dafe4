#include "heft/sim/tracking_env.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/robot/pd_controller.h"
#include "heft/sim/action_map.h"
#include "heft/sim/env_config.h"

namespace heft {

PrivilegedOffsets PrivilegedOffsets::From(const ObsLayout& l) {
  PrivilegedOffsets o;
  o.ref = ReferenceOffsets::From(l, "clean_");
  o.root_pos_error = l.Get("root_pos_error").offset;
  if (l.Has("root_displacement_error")) o.root_displacement_error = l.Get("root_displacement_error").offset;
  o.root_rot_error = l.Get("root_rot_error").offset;
  o.keypoint_pos_error = l.Get("keypoint_pos_error").offset;
  o.root_lin_vel = l.Get("root_lin_vel").offset;
  o.foot_contact = l.Get("foot_contact").offset;
  o.payload_force = l.Get("payload_force").offset;
  o.payload_load = l.Get("payload_load").offset;
  o.randomization = l.Get("randomization").offset;
  return o;
}

CriticOffsets CriticOffsets::From(const ObsLayout& l) {
  CriticOffsets o;
  o.root_height = l.Get("critic/root_height").offset;
  o.keypoint_height = l.Get("critic/keypoint_height").offset;
  o.keypoint_lin_vel_error = l.Get("critic/keypoint_lin_vel_error").offset;
  return o;
}

std::shared_ptr<EnvShared> EnvShared::Create(const config::EnvConfig& config,
                                             std::shared_ptr<const RobotModel> robot,
                                             std::shared_ptr<const MotionSet> motions,
                                             std::shared_ptr<const WindowCaps> caps) {
  HEFT_CHECK(robot != nullptr && motions != nullptr);
  CheckMotions(*motions, *robot, config.control_dt());
  auto shared = std::make_shared<EnvShared>();
  shared->config = config;
  shared->robot = robot;
  shared->motions = motions;
  if (caps) {
    shared->caps = caps;
  } else if (config.payload().has_caps_file() && !config.payload().caps_file().empty()) {
    shared->caps = LoadWindowCaps(config.payload().caps_file(), config.payload().global_cap_kg(),
                                  config.payload().window_s(), robot->name());
  } else {
    shared->caps = std::make_shared<WindowCaps>(config.payload().global_cap_kg());
  }
  shared->layouts = BuildObsLayouts(config, robot->num_joints(), robot->num_keypoints());
  shared->reward_params = RewardParams::FromConfig(config.reward());
  shared->student_offsets = ActorOffsets::From(shared->layouts.student);
  shared->teacher_offsets = ActorOffsets::From(shared->layouts.teacher);
  shared->privileged_offsets = PrivilegedOffsets::From(shared->layouts.privileged);
  shared->critic_offsets = CriticOffsets::From(shared->layouts.critic);
  shared->substeps = SubstepsPerControlStep(config);
  shared->max_episode_steps =
      std::max(1, static_cast<int>(std::lround(config.termination().max_episode_s() / config.control_dt())));
  shared->progress = config.initial_progress();
  return shared;
}

void EnvShared::CheckMotions(const MotionSet& motions, const RobotModel& robot_model, double control_dt) {
  if (motions.empty()) ThrowError("env: the motion set is empty; give at least one clip");
  const RobotModel* robot = &robot_model;
  const double control_hz = 1.0 / control_dt;
  for (const auto& m : motions.motions()) {
    for (const Clip* clip : {m.clean.get(), m.raw.get()}) {
      if (std::abs(clip->fps - control_hz) > 1e-6) {
        ThrowError("motion '{}': fps {} differs from the control rate {} Hz (resample the clip)", clip->name,
                   clip->fps, control_hz);
      }
      if (clip->joint_names != robot->joint_names()) {
        ThrowError("motion '{}': joint names do not match robot '{}' (first: '{}' vs '{}')", clip->name,
                   robot->name(), clip->joint_names.empty() ? "" : clip->joint_names[0],
                   robot->joint_names()[0]);
      }
      if (clip->body_names != robot->keypoint_names()) {
        ThrowError("motion '{}': body names do not match robot '{}' keypoint_bodies", clip->name, robot->name());
      }
    }
  }
}

TrackingEnv::TrackingEnv(std::shared_ptr<const EnvShared> shared, uint64_t stream)
    : shared_(std::move(shared)),
      robot_(*shared_->robot),
      config_(shared_->config),
      nq_(robot_.num_joints()),
      nk_(robot_.num_keypoints()),
      rng_(shared_->config.seed(), stream),
      payload_(shared_->config.payload()),
      randomizer_(shared_->config.randomization(), robot_) {
  model_ = mj_copyModel(nullptr, robot_.model());
  model_->opt.timestep = config_.physics_dt();
  ApplyPhysicsConfig(config_.physics(), model_);
  data_ = mj_makeData(model_);
  state_.Allocate(nq_, nk_);
  dr_.Allocate(nq_);

  geom_foot_.assign(model_->ngeom, -1);
  for (int g = 0; g < model_->ngeom; ++g) {
    for (int side = 0; side < 2; ++side) {
      if (model_->geom_bodyid[g] == robot_.foot_body_ids()[side]) geom_foot_[g] = static_cast<int8_t>(side);
    }
  }
  action_.assign(nq_, 0.0);
  previous_action_.assign(nq_, 0.0);
  const auto& obs = config_.observation();
  action_history_.Init(std::max(obs.previous_actions(), TeacherPreviousActions(obs)), nq_);
  target_.assign(nq_, 0.0);
  previous_target_.assign(nq_, 0.0);
  kp_.assign(nq_, 0.0);
  kd_.assign(nq_, 0.0);
  torque_.assign(nq_, 0.0);

  history_.Init(std::max(MaxStep(obs.proprio_history_steps()), MaxStep(TeacherHistorySteps(obs))), nq_);
  history_frame_.assign(6 + 2 * nq_, 0.0);
  root_error_trace_.assign(3 * static_cast<size_t>(std::max(0, obs.displacement_error_steps()) + 1), 0.0);
  // The boot indicator covers the student's padded history (as deployed).
  boot_steps_ = MaxStep(obs.proprio_history_steps());
}

TrackingEnv::~TrackingEnv() {
  mj_deleteData(data_);
  mj_deleteModel(model_);
}

const double* TrackingEnv::applied_force(int side) const {
  return data_->xfrc_applied + 6 * robot_.payload_body_ids()[side];
}

void TrackingEnv::ApplyModelRandomization() {
  randomizer_.Sample(rng_, &dr_, disturbance_strength_);
  std::vector<double>& extra = torque_;  // scratch before the episode starts
  const bool standby = config_.pd().gain_set() == config::PdConfig::STANDBY;
  const double kp_gain = standby ? robot_.spec().standby_kp_scale() : 1.0;
  const double kd_gain = standby ? robot_.spec().standby_kd_scale() : 1.0;
  for (int j = 0; j < nq_; ++j) {
    kp_[j] = robot_.kp()[j] * kp_gain * dr_.kp_scale[j];
    kd_[j] = robot_.kd()[j] * kd_gain * dr_.kd_scale[j];
    extra[j] = config_.pd().implicit_damping() ? kd_[j] : 0.0;
  }
  randomizer_.Apply(dr_, extra, model_);
  // Recompute the model constants that depend on mass, inertia and armature
  // (subtree masses, body/dof inverse weights used by the constraint solver).
  if (config_.randomization().enabled()) mj_setConst(model_, data_);
  std::fill(torque_.begin(), torque_.end(), 0.0);
}

void TrackingEnv::ResetSampled(const ClipSampler& sampler, const EnvOutputs& out) {
  const int motion = sampler.Sample(rng_);
  const Clip& clip = *(*shared_->motions)[motion].clean;
  const int min_remaining =
      static_cast<int>(std::lround(config_.reset().min_remaining_s() / config_.control_dt()));
  const int last_start = std::max(0, clip.num_frames - 1 - min_remaining);
  Reset(motion, static_cast<int>(rng_.UniformInt(last_start + 1)), out);
}

void TrackingEnv::Reset(int motion, int start_frame, const EnvOutputs& out) {
  HEFT_CHECK(motion >= 0 && motion < static_cast<int>(shared_->motions->size()));
  const ReferenceMotion& ref = (*shared_->motions)[motion];
  motion_ = motion;
  start_frame_ = std::clamp(start_frame, 0, ref.clean->num_frames - 1);
  episode_step_ = 0;
  terminated_ = truncated_ = false;
  cause_ = TerminationCause::kNone;
  episode_return_ = 0;

  disturbance_strength_ = DisturbanceStrength(config_.disturbance_curriculum(), shared_->progress);
  ApplyModelRandomization();
  mj_resetData(model_, data_);
  physics_warnings_seen_ = 0;

  // Reference-state initialization from the clean stream.
  const FrameView f = ClipFrame(*ref.clean, start_frame_);
  double root[3] = {f.root_pos[0], f.root_pos[1], f.root_pos[2] + config_.reset().root_height_offset_m()};
  WriteRobotQpos(robot_, root, f.root_quat, f.joint_pos, data_);
  WriteRobotQvel(robot_, f.root_quat, f.root_lin_vel, f.root_ang_vel, f.joint_vel, data_);
  mj_forward(model_, data_);
  for (int j = 0; j < nq_; ++j) {
    // Hold the reference joints until the first action.
    target_[j] = previous_target_[j] = f.joint_pos[j];
    action_[j] = previous_action_[j] = 0.0;
  }
  action_history_.Clear();

  const auto& dr = config_.randomization();
  next_push_s_ = dr.enabled() ? rng_.Uniform(dr.push_interval_s().min(), dr.push_interval_s().max()) : 1e30;

  payload_.Reset(*shared_->caps, ref.name, start_frame_ / ref.clean->fps, shared_->progress, rng_);
  for (int side = 0; side < 2; ++side) {
    double* xf = data_->xfrc_applied + 6 * robot_.payload_body_ids()[side];
    const Vec3& force = side == 0 ? payload_.left_force() : payload_.right_force();
    for (int i = 0; i < 3; ++i) xf[i] = force[i];
  }

  ReadRobotState(robot_, model_, data_, &state_);
  ComputeFootContacts();
  for (int side = 0; side < 2; ++side) {
    touchdown_[side] = false;
    air_time_[side] = touchdown_air_time_[side] = 0.0;
  }
  // Fill the whole history with the first frame (the boot indicator marks
  // these padded steps).
  for (int i = 0; i < history_.length(); ++i) PushHistory();
  RecordRootError();

  WriteObservations(out);
  if (out.reward) *out.reward = 0.0f;
  if (out.reward_terms) std::fill(out.reward_terms, out.reward_terms + kNumRewardTerms, 0.0f);
  if (out.terminated) *out.terminated = 0;
  if (out.truncated) *out.truncated = 0;
}

void TrackingEnv::ComputeFootContacts() {
  foot_contact_[0] = foot_contact_[1] = 0;
  const int floor = robot_.floor_geom_id();
  for (int c = 0; c < data_->ncon; ++c) {
    const mjContact& con = data_->contact[c];
    if (con.dist > 0) continue;
    int other = -1;
    if (con.geom1 == floor) other = con.geom2;
    if (con.geom2 == floor) other = con.geom1;
    if (other >= 0 && geom_foot_[other] >= 0) foot_contact_[geom_foot_[other]] = 1;
  }
}

void TrackingEnv::PushHistory() {
  double* f = history_frame_.data();
  const Quat q = QuatFromWxyz(state_.root_quat.data());
  const Vec3 g = ProjectedGravity(q);
  const auto& noise = config_.observation_noise();
  const bool noisy = noise.enabled();
  const double s = disturbance_strength_;
  auto n = [&](double scale) { return noisy ? rng_.Uniform(-scale, scale) * s : 0.0; };
  for (int i = 0; i < 3; ++i) f[i] = state_.root_ang_vel_local[i] + n(noise.gyro());
  for (int i = 0; i < 3; ++i) f[3 + i] = g[i] + n(noise.gravity());
  for (int j = 0; j < nq_; ++j) f[6 + j] = state_.joint_pos[j] + n(noise.joint_pos());
  for (int j = 0; j < nq_; ++j) f[6 + nq_ + j] = state_.joint_vel[j] + n(noise.joint_vel());
  history_.Push(f, f + 3, f + 6, f + 6 + nq_);
}

void TrackingEnv::RecordRootError() {
  const int n = config_.observation().displacement_error_steps();
  if (n <= 0) return;
  const FrameView r = ClipFrame(*(*shared_->motions)[motion_].clean, start_frame_ + episode_step_);
  double* e = &root_error_trace_[3 * static_cast<size_t>(episode_step_ % (n + 1))];
  for (int c = 0; c < 3; ++c) e[c] = r.root_pos[c] - state_.root_pos[c];
}

void TrackingEnv::Step(const float* action, const EnvOutputs& out) {
  const ReferenceMotion& ref = (*shared_->motions)[motion_];

  // Actions: q_target = offset + scale * clip(a), the offset being the
  // default pose or the raw reference's current joints (heft/sim/action_map.h);
  // the applied action is the newest of the observation's previous actions.
  std::copy(action_.begin(), action_.end(), previous_action_.begin());
  std::copy(target_.begin(), target_.end(), previous_target_.begin());
  const double* q_ref_raw = ClipFrame(*ref.raw, start_frame_ + episode_step_).joint_pos;
  for (int j = 0; j < nq_; ++j) {
    const double a = std::isfinite(action[j]) ? static_cast<double>(action[j]) : 0.0;
    action_[j] = a;
    target_[j] = JointTargetForAction(config_.action(), robot_, j, a, q_ref_raw);
  }
  action_history_.Push(action_.data());

  // Payload for this control step (world-frame forces on the wrist-roll links).
  const double since_reset = episode_step_ * config_.control_dt();
  payload_.Update(*shared_->caps, ref.name, (start_frame_ + episode_step_) / ref.clean->fps, since_reset,
                  shared_->progress, rng_);
  for (int side = 0; side < 2; ++side) {
    double* xf = data_->xfrc_applied + 6 * robot_.payload_body_ids()[side];
    const Vec3& force = side == 0 ? payload_.left_force() : payload_.right_force();
    for (int i = 0; i < 3; ++i) xf[i] = force[i];
  }

  // Pushes: a random root velocity change.
  if (since_reset >= next_push_s_) {
    const auto& dr = config_.randomization();
    double* qvel = data_->qvel + robot_.root_dof_adr();
    const double lin = disturbance_strength_ * dr.push_max_linear_mps(), ang = disturbance_strength_ * dr.push_max_angular_rps();
    qvel[0] += rng_.Uniform(-lin, lin);
    qvel[1] += rng_.Uniform(-lin, lin);
    for (int i = 3; i < 6; ++i) qvel[i] += rng_.Uniform(-ang, ang);
    next_push_s_ = since_reset + rng_.Uniform(dr.push_interval_s().min(), dr.push_interval_s().max());
    mj_step1(model_, data_);
  }

  // Physics substeps; mj_step1 is current on entry and on exit.
  const bool implicit = config_.pd().implicit_damping();
  const auto& qadr = robot_.joint_qpos_adr();
  const auto& dadr = robot_.joint_dof_adr();
  const auto& act = robot_.actuator_ids();
  for (int s = 0; s < shared_->substeps; ++s) {
    const std::vector<double>& tgt = s < dr_.action_delay_substeps ? previous_target_ : target_;
    for (int j = 0; j < nq_; ++j) {
      const double q = data_->qpos[qadr[j]];
      const double qd = data_->qvel[dadr[j]];
      // tau = clip(kp (q* - q) - kd qd, +-limit)
      const double tau = PdTorque(tgt[j], q, qd, kp_[j], kd_[j], robot_.torque_limit()[j]);
      torque_[j] = tau;
      data_->ctrl[act[j]] = tau;
      // Implicit mode: MuJoCo applies -kd qd(t+h) through dof damping; add
      // back the explicit kd qd so the net torque is the clipped PD torque.
      if (implicit) data_->qfrc_applied[dadr[j]] = kd_[j] * qd;
    }
    mj_step2(model_, data_);
    // mj_step saves the warm start for the next constraint solve; the split
    // pipeline must do it itself (PGS needs it to converge in few sweeps).
    mju_copy(data_->qacc_warmstart, data_->qacc, model_->nv);
    mj_step1(model_, data_);
  }
  ++episode_step_;

  ReadRobotState(robot_, model_, data_, &state_);
  ComputeFootContacts();
  for (int side = 0; side < 2; ++side) {
    touchdown_[side] = false;
    if (foot_contact_[side]) {
      if (air_time_[side] > 0) {
        touchdown_[side] = true;
        touchdown_air_time_[side] = air_time_[side];
      }
      air_time_[side] = 0;
    } else {
      air_time_[side] += config_.control_dt();
    }
  }

  cause_ = CheckTermination();
  terminated_ = cause_ != TerminationCause::kNone;
  const int frame = start_frame_ + episode_step_;
  truncated_ = !terminated_ && (frame >= ref.clean->num_frames - 1 || episode_step_ >= shared_->max_episode_steps);

  double terms[kNumRewardTerms];
  RewardInputs in;
  FillRewardInputs(frame, &in);
  const double reward = ComputeRewards(shared_->reward_params, in, terms);
  episode_return_ += reward;

  PushHistory();
  RecordRootError();
  WriteObservations(out);
  *out.reward = static_cast<float>(reward);
  for (int k = 0; k < kNumRewardTerms; ++k) out.reward_terms[k] = static_cast<float>(terms[k]);
  *out.terminated = terminated_ ? 1 : 0;
  *out.truncated = truncated_ ? 1 : 0;
}

void TrackingEnv::FillRewardInputs(int frame, RewardInputs* in) const {
  in->robot.root_pos = state_.root_pos.data();
  in->robot.root_quat = state_.root_quat.data();
  in->robot.root_lin_vel = state_.root_lin_vel.data();
  in->robot.root_ang_vel = state_.root_ang_vel.data();
  in->robot.joint_pos = state_.joint_pos.data();
  in->robot.joint_vel = state_.joint_vel.data();
  in->robot.body_pos = state_.body_pos.data();
  in->robot.body_quat = state_.body_quat.data();
  in->robot.body_lin_vel = state_.body_lin_vel.data();
  in->robot.body_ang_vel = state_.body_ang_vel.data();
  in->robot.foot_contact = foot_contact_;
  in->reference = ClipFrame(*(*shared_->motions)[motion_].clean, frame);
  in->num_joints = nq_;
  in->num_keypoints = nk_;
  in->action = action_.data();
  in->previous_action = previous_action_.data();
  in->torque = torque_.data();
  in->torque_limit = robot_.torque_limit().data();
  in->joint_lower = robot_.joint_lower().data();
  in->joint_upper = robot_.joint_upper().data();
  for (int side = 0; side < 2; ++side) {
    in->foot_keypoint[side] = robot_.foot_keypoints()[side];
    in->touchdown[side] = touchdown_[side];
    in->air_time_s[side] = touchdown_air_time_[side];
  }
  in->terminated = terminated_;
}

double TrackingEnv::EvaluateRewards(int frame, double* terms) {
  ReadRobotState(robot_, model_, data_, &state_);
  ComputeFootContacts();
  RewardInputs in;
  FillRewardInputs(frame, &in);
  return ComputeRewards(shared_->reward_params, in, terms);
}

const char* TerminationCauseName(TerminationCause cause) {
  switch (cause) {
    case TerminationCause::kNone: return "none";
    case TerminationCause::kPhysics: return "physics";
    case TerminationCause::kRootHeight: return "root_height";
    case TerminationCause::kRootXy: return "root_xy";
    case TerminationCause::kGravity: return "gravity";
    case TerminationCause::kKeypointHeight: return "keypoint_height";
  }
  return "unknown";
}

TerminationCause TrackingEnv::CheckTermination() {
  // Physics failure: MuJoCo resets the state and counts a warning.
  int warnings = 0;
  for (int w : {mjWARN_BADQPOS, mjWARN_BADQVEL, mjWARN_BADQACC}) warnings += data_->warning[w].number;
  const bool physics_failed = warnings != physics_warnings_seen_ || !std::isfinite(state_.root_pos[2]);
  physics_warnings_seen_ = warnings;
  if (physics_failed) return TerminationCause::kPhysics;
  if (episode_step_ * config_.control_dt() <= config_.termination().grace_period_s()) return TerminationCause::kNone;

  const auto& t = config_.termination();
  const FrameView r = ClipFrame(*(*shared_->motions)[motion_].clean, start_frame_ + episode_step_);
  // |z - z_ref| > threshold
  if (std::abs(state_.root_pos[2] - r.root_pos[2]) > t.root_height_error_m()) return TerminationCause::kRootHeight;
  // ||xy - xy_ref|| > threshold (0 = off)
  if (t.root_xy_error_m() > 0 &&
      std::hypot(state_.root_pos[0] - r.root_pos[0], state_.root_pos[1] - r.root_pos[1]) > t.root_xy_error_m()) {
    return TerminationCause::kRootXy;
  }
  // ||g_body - g_body_ref|| > threshold
  const Vec3 g = ProjectedGravity(QuatFromWxyz(state_.root_quat.data()));
  const Vec3 gr = ProjectedGravity(QuatFromWxyz(r.root_quat));
  if ((g - gr).norm() > t.gravity_error()) return TerminationCause::kGravity;
  for (int k : robot_.termination_keypoints()) {
    if (std::abs(state_.body_pos[3 * k + 2] - r.body_pos[3 * k + 2]) > t.keypoint_height_error_m()) {
      return TerminationCause::kKeypointHeight;
    }
  }
  return TerminationCause::kNone;
}

void TrackingEnv::WriteActor(const ActorOffsets& offsets, bool teacher, float* out) const {
  const auto& obs = config_.observation();
  const auto& steps = teacher ? obs.teacher_reference_steps() : obs.student_reference_steps();
  if (offsets.boot >= 0) out[offsets.boot] = episode_step_ < boot_steps_ ? 1.0f : 0.0f;
  // Measured (noisy) joint positions: the newest history frame.
  const double* q_meas = history_.Frame(0) + 6;
  const ClipReferenceFrames raw(*(*shared_->motions)[motion_].raw, start_frame_ + episode_step_);
  WriteReferenceObservation(raw, steps, offsets.ref, state_.root_quat.data(), q_meas, nq_, out);
  if (teacher) {
    WriteProprioObservation(history_, action_history_, TeacherHistorySteps(obs), TeacherPreviousActions(obs), offsets,
                            out);
  } else {
    WriteProprioObservation(history_, action_history_, obs.proprio_history_steps(), obs.previous_actions(), offsets,
                            out);
  }
}

void TrackingEnv::WritePrivileged(float* out) const {
  const PrivilegedOffsets& po = shared_->privileged_offsets;
  const ReferenceMotion& ref = (*shared_->motions)[motion_];
  const ClipReferenceFrames clean(*ref.clean, start_frame_ + episode_step_);
  WriteReferenceObservation(clean, config_.observation().teacher_reference_steps(), po.ref, state_.root_quat.data(),
                            state_.joint_pos.data(), nq_, out);

  const FrameView r = ClipFrame(*ref.clean, start_frame_ + episode_step_);
  const Quat q = QuatFromWxyz(state_.root_quat.data());
  const Quat q_inv = q.conjugate();
  const Quat qr = QuatFromWxyz(r.root_quat);
  const Vec3 p = Vec3From(state_.root_pos.data());
  const Vec3 pr = Vec3From(r.root_pos);

  const Vec3 dp = q_inv * (pr - p);
  float* o = out + po.root_pos_error;
  for (int c = 0; c < 3; ++c) o[c] = static_cast<float>(dp[c]);
  if (po.root_displacement_error >= 0) {
    // (p_ref - p)(t) - (p_ref - p)(t0), t0 = max(0, t - N), robot frame.
    const int n = config_.observation().displacement_error_steps();
    const int t0 = std::max(0, episode_step_ - n);
    const Vec3 e0 = Vec3From(&root_error_trace_[3 * static_cast<size_t>(t0 % (n + 1))]);
    const Vec3 d = q_inv * ((pr - p) - e0);
    o = out + po.root_displacement_error;
    for (int c = 0; c < 3; ++c) o[c] = static_cast<float>(d[c]);
  }
  Rot6d(q_inv * qr, out + po.root_rot_error);
  o = out + po.keypoint_pos_error;
  for (int k = 0; k < nk_; ++k) {
    const Vec3 x = q_inv * (Vec3From(&state_.body_pos[3 * k]) - p);
    const Vec3 xr = qr.conjugate() * (Vec3From(r.body_pos + 3 * k) - pr);
    for (int c = 0; c < 3; ++c) o[3 * k + c] = static_cast<float>(xr[c] - x[c]);
  }
  o = out + po.root_lin_vel;
  for (int c = 0; c < 3; ++c) o[c] = static_cast<float>(state_.root_lin_vel_local[c]);
  o = out + po.foot_contact;
  o[0] = foot_contact_[0];
  o[1] = foot_contact_[1];
  // Payload state, body frame, scaled to O(1).
  o = out + po.payload_force;
  const Vec3 fl = q_inv * payload_.left_force() / 100.0;
  const Vec3 fr = q_inv * payload_.right_force() / 100.0;
  for (int c = 0; c < 3; ++c) {
    o[c] = static_cast<float>(fl[c]);
    o[3 + c] = static_cast<float>(fr[c]);
  }
  o = out + po.payload_load;
  o[0] = static_cast<float>(payload_.applied_load_kg() / 30.0);
  o[1] = static_cast<float>(payload_.cap_kg() / 30.0);
  o = out + po.randomization;
  o[0] = static_cast<float>(dr_.friction_scale);
  o[1] = static_cast<float>(dr_.mass_ratio);
  for (int c = 0; c < 3; ++c) o[2 + c] = static_cast<float>(dr_.com_offset[c] * 10.0);
  o[5] = static_cast<float>(dr_.armature_scale);
  o[6] = static_cast<float>(dr_.action_delay_substeps) / static_cast<float>(std::max(1, shared_->substeps));
  for (int j = 0; j < nq_; ++j) {
    o[7 + j] = static_cast<float>(dr_.kp_scale[j]);
    o[7 + nq_ + j] = static_cast<float>(dr_.kd_scale[j]);
  }
}

void TrackingEnv::WriteObservations(const EnvOutputs& out) {
  const auto& layouts = shared_->layouts;
  if (out.student_obs) WriteActor(shared_->student_offsets, /*teacher=*/false, out.student_obs);
  float* teacher = out.teacher_obs;
  float* privileged = out.privileged_obs;
  if (teacher) WriteActor(shared_->teacher_offsets, /*teacher=*/true, teacher);
  if (privileged) WritePrivileged(privileged);
  if (out.critic_obs) {
    float* c = out.critic_obs;
    const int td = layouts.teacher.dim(), pd = layouts.privileged.dim();
    if (teacher) {
      std::memcpy(c, teacher, sizeof(float) * td);
    } else {
      WriteActor(shared_->teacher_offsets, /*teacher=*/true, c);
    }
    if (privileged) {
      std::memcpy(c + td, privileged, sizeof(float) * pd);
    } else {
      WritePrivileged(c + td);
    }
    const CriticOffsets& co = shared_->critic_offsets;
    const FrameView r = ClipFrame(*(*shared_->motions)[motion_].clean, start_frame_ + episode_step_);
    c[co.root_height] = static_cast<float>(state_.root_pos[2]);
    float* kh = c + co.keypoint_height;
    float* kv = c + co.keypoint_lin_vel_error;
    for (int k = 0; k < nk_; ++k) {
      kh[k] = static_cast<float>(state_.body_pos[3 * k + 2]);
      for (int i = 0; i < 3; ++i) kv[3 * k + i] = static_cast<float>(r.body_lin_vel[3 * k + i] - state_.body_lin_vel[3 * k + i]);
    }
  }
}

}  // namespace heft

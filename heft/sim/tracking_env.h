// One tracking environment: a MuJoCo robot following a reference motion
// under WPC payloads and domain randomization, at 200 Hz physics and 50 Hz
// control (Table "Training hyperparameters").
//
// Step pipeline (MuJoCo's mj_step split in two, so the kinematics that
// observations and rewards read cost nothing extra): the env keeps mj_step1
// (positions, velocities, collisions) current for the present state. Each
// substep computes PD torques from qpos/qvel, runs mj_step2 (actuation,
// acceleration, constraints, integration), then mj_step1 for the new state.
//
// PMG: actor observations read the raw stream (S_raw); rewards, the
// privileged observation and terminations read S_clean; the critic sees
// both (the teacher's deployable observation, then the privileged one). The
// payload appears only in privileged observations. Observation noise
// applies to the measured signals the actors see (gyro, gravity, joints);
// privileged inputs use the true state.
//
// Not thread-safe; the vector env steps each env from one thread at a time.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include <mujoco/mujoco.h>

#include "heft/common/rng.h"
#include "heft/env.pb.h"
#include "heft/motion/motion_set.h"
#include "heft/robot/robot_model.h"
#include "heft/robot/robot_state.h"
#include "heft/sim/actor_observation.h"
#include "heft/sim/clip_sampler.h"
#include "heft/sim/observation_layout.h"
#include "heft/sim/payload.h"
#include "heft/sim/randomization.h"
#include "heft/sim/rewards.h"

namespace heft {

struct PrivilegedOffsets {
  ReferenceOffsets ref;
  int root_pos_error = 0, root_rot_error = 0, keypoint_pos_error = 0, root_lin_vel = 0;
  int foot_contact = 0, payload_force = 0, payload_load = 0, randomization = 0;
  int root_displacement_error = -1;  // -1: absent (displacement_error_steps 0)
  static PrivilegedOffsets From(const ObsLayout& layout);
};

struct CriticOffsets {
  int root_height = 0, keypoint_height = 0, keypoint_lin_vel_error = 0;
  static CriticOffsets From(const ObsLayout& layout);
};

// Data shared by all envs of a vector env, written only between steps
// (progress; the motions, by VectorEnv::ReplaceMotions).
struct EnvShared {
  std::shared_ptr<const RobotModel> robot;
  config::EnvConfig config;  // defaults applied, validated
  EnvObsLayouts layouts;
  std::shared_ptr<const MotionSet> motions;
  std::shared_ptr<const WindowCaps> caps;
  RewardParams reward_params;
  ActorOffsets student_offsets, teacher_offsets;
  PrivilegedOffsets privileged_offsets;
  CriticOffsets critic_offsets;
  int substeps = 4;
  int max_episode_steps = 0;
  // Training progress p in [0, 1] for WPC; written only between steps.
  double progress = 0.0;

  // Builds from a config (defaults applied) and motions. Throws heft::Error
  // if a motion's fps is not the control rate or its joints do not match
  // the robot.
  static std::shared_ptr<EnvShared> Create(const config::EnvConfig& config,
                                           std::shared_ptr<const RobotModel> robot,
                                           std::shared_ptr<const MotionSet> motions,
                                           std::shared_ptr<const WindowCaps> caps = nullptr);
  // Throws heft::Error as Create does if `motions` is empty or a motion does
  // not fit the robot and control rate.
  static void CheckMotions(const MotionSet& motions, const RobotModel& robot, double control_dt);
};

// Why an episode ended early, in the order CheckTermination tests them
// (the first that holds is reported).
enum class TerminationCause : uint8_t {
  kNone = 0,
  kPhysics,         // MuJoCo warned (bad qpos/qvel/qacc) or the state is not finite
  kRootHeight,      // |z - z_ref| > root_height_error_m
  kRootXy,          // ||xy - xy_ref|| > root_xy_error_m
  kGravity,         // ||g - g_ref|| > gravity_error
  kKeypointHeight,  // a termination keypoint's height error > keypoint_height_error_m
};
constexpr int kNumTerminationCauses = static_cast<int>(TerminationCause::kKeypointHeight) + 1;
// "none", "physics", "root_height", "root_xy", "gravity", "keypoint_height".
const char* TerminationCauseName(TerminationCause cause);

// Where one env writes its results (slices of the vector env's buffers).
struct EnvOutputs {
  float* student_obs = nullptr;
  float* teacher_obs = nullptr;
  float* privileged_obs = nullptr;
  float* critic_obs = nullptr;
  float* reward = nullptr;
  float* reward_terms = nullptr;  // kNumRewardTerms weighted values
  uint8_t* terminated = nullptr;
  uint8_t* truncated = nullptr;
};

class TrackingEnv {
 public:
  // `stream` selects this env's random stream of the config's seed.
  TrackingEnv(std::shared_ptr<const EnvShared> shared, uint64_t stream);
  ~TrackingEnv();
  TrackingEnv(const TrackingEnv&) = delete;
  TrackingEnv& operator=(const TrackingEnv&) = delete;

  // Reference-state initialization at `start_frame` of `motion`: samples
  // randomization and payload, sets the robot to the clean reference frame
  // and writes the first observations.
  void Reset(int motion, int start_frame, const EnvOutputs& out);
  // Same, with the motion from `sampler` and a uniform start frame.
  void ResetSampled(const ClipSampler& sampler, const EnvOutputs& out);

  // Applies `action` (num_joints, residual joint-position command) for one
  // control step and writes reward, terms, termination/time-out flags and
  // the next observations. After a termination or time-out the caller
  // resets the env.
  void Step(const float* action, const EnvOutputs& out);

  int motion() const { return motion_; }
  int start_frame() const { return start_frame_; }
  int frame() const { return start_frame_ + episode_step_; }
  int episode_step() const { return episode_step_; }
  bool terminated() const { return terminated_; }
  // Why the last Step() terminated (kNone when it did not).
  TerminationCause termination_cause() const { return cause_; }
  bool truncated() const { return truncated_; }
  double episode_return() const { return episode_return_; }

  // Labeling: this env carries exactly `load_kg` in every window from the
  // next Reset on (PayloadModel::SetLoadOverrideKg; negative: back to the
  // config). Needs payload.enabled.
  void SetPayloadLoadOverrideKg(double load_kg) { payload_.SetLoadOverrideKg(load_kg); }

  // For tests and tools.
  const mjModel* model() const { return model_; }
  mjData* data() { return data_; }
  const mjData* data() const { return data_; }
  const PayloadModel& payload() const { return payload_; }
  const RandomizationState& randomization() const { return dr_; }
  const RobotStateBuffer& robot_state() const { return state_; }
  const std::vector<double>& last_torque() const { return torque_; }
  const double* applied_force(int side) const;
  // Recomputes rewards for the current state against clean frame `frame`
  // (used by tests; Step() does this itself).
  double EvaluateRewards(int frame, double* terms);

 private:
  void ApplyModelRandomization();
  void ComputeFootContacts();
  void PushHistory();
  // Records this step's world-frame root error (clean reference - robot)
  // for the root_displacement_error block.
  void RecordRootError();
  TerminationCause CheckTermination();
  void WriteObservations(const EnvOutputs& out);
  // The student's or the teacher's actor observation.
  void WriteActor(const ActorOffsets& offsets, bool teacher, float* out) const;
  void WritePrivileged(float* out) const;
  void FillRewardInputs(int frame, RewardInputs* in) const;

  std::shared_ptr<const EnvShared> shared_;
  const RobotModel& robot_;
  const config::EnvConfig& config_;
  const int nq_;
  const int nk_;
  mjModel* model_ = nullptr;
  mjData* data_ = nullptr;
  Rng rng_;
  PayloadModel payload_;
  DomainRandomizer randomizer_;
  RandomizationState dr_;

  int motion_ = 0, start_frame_ = 0, episode_step_ = 0;
  bool terminated_ = false, truncated_ = false;
  TerminationCause cause_ = TerminationCause::kNone;
  double episode_return_ = 0;
  double next_push_s_ = 0;
  // The disturbance curriculum's strength for this episode (set at Reset).
  double disturbance_strength_ = 1.0;
  int physics_warnings_seen_ = 0;

  RobotStateBuffer state_;
  uint8_t foot_contact_[2] = {0, 0};
  bool touchdown_[2] = {false, false};
  double air_time_[2] = {0, 0}, touchdown_air_time_[2] = {0, 0};
  std::vector<int8_t> geom_foot_;  // per geom: -1, or foot side

  // Actions: the applied ones, newest first (the observation's previous
  // actions); targets for the delay.
  std::vector<double> action_, previous_action_;
  ActionHistory action_history_;
  std::vector<double> target_, previous_target_;
  std::vector<double> kp_, kd_, torque_;

  // Proprioceptive history, with observation noise baked in when a frame
  // is recorded; history_frame_ is the frame being recorded.
  ProprioHistory history_;
  std::vector<double> history_frame_;
  // With observation.displacement_error_steps N > 0: the world-frame root
  // error of the last N + 1 episode steps, 3 per step, at step % (N + 1).
  std::vector<double> root_error_trace_;
  int boot_steps_ = 0;
};

}  // namespace heft

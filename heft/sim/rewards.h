// The 17 reward terms of Table "Reward terms for training". Tracking terms
// are r_k = w_k * exp(-e_k / sigma_k) and compare the robot with S_clean.
//
// heft's definitions where the table is terse:
// - Root linear/angular velocity errors compare body-frame velocities.
// - Keypoint position and rotation errors are body-frame (relative to the
//   root); keypoint velocities are world-frame.
// - Reference foot air time (sparse): at a robot-foot touchdown while the
//   clean reference foot is in contact, r += min(air_time, max_air_time_s).
// - Dense foot contact: per foot, -1 on a contact mismatch; when robot and
//   reference agree, -min(1, |z_f - z_ref_f| / foot_height_scale_m);
//   averaged over the two feet.
// - Joint position limit: -sum_l violation_l / range_l outside the soft
//   limits (soft_joint_limit_fraction of the range, centred).
// - Joint torque limit: -sum_l max(0, |tau_l| - f * limit_l) / limit_l.
#pragma once

#include <array>
#include <string>

#include "heft/env.pb.h"
#include "heft/motion/clip.h"

namespace heft {

enum RewardTerm : int {
  kRootPosition = 0,
  kRootRotation,
  kRootLinearVelocity,
  kRootAngularVelocity,
  kKeypointPosition,
  kKeypointLinearVelocity,
  kKeypointRotation,
  kKeypointAngularVelocity,
  kJointPosition,
  kJointVelocity,
  kSurvival,
  kJointVelocityRegularizer,
  kActionRateRegularizer,
  kReferenceFootAirTime,
  kDenseFootContact,
  kJointPositionLimit,
  kJointTorqueLimit,
  kNumRewardTerms
};

// Number of tracking terms (the first ten).
constexpr int kNumTrackingTerms = 10;

// Snake-case names, in RewardTerm order ("root_position", ...).
const std::array<std::string, kNumRewardTerms>& RewardTermNames();

// Weights and constants resolved from RewardConfig.
struct RewardParams {
  std::array<double, kNumRewardTerms> weight{};
  std::array<double, kNumTrackingTerms> sigma{};
  double soft_joint_limit_fraction = 0.9;
  double soft_torque_limit_fraction = 0.75;
  double max_air_time_s = 0.5;
  double foot_height_scale_m = 0.1;

  static RewardParams FromConfig(const config::RewardConfig& config);
};

// Everything one step's reward depends on. Pointers are not owned.
struct RewardInputs {
  FrameView robot;       // measured state (robot.foot_contact = measured contact)
  FrameView reference;   // S_clean at this step
  int num_joints = 0;
  int num_keypoints = 0;
  const double* action = nullptr;           // a_t (num_joints)
  const double* previous_action = nullptr;  // a_{t-1}
  const double* torque = nullptr;           // applied PD torque (num_joints)
  const double* torque_limit = nullptr;
  const double* joint_lower = nullptr;
  const double* joint_upper = nullptr;
  int foot_keypoint[2] = {0, 0};            // keypoint index of each foot
  bool touchdown[2] = {false, false};       // robot foot landed this step
  double air_time_s[2] = {0.0, 0.0};        // air time before that touchdown
  bool terminated = false;
};

// Writes the weighted term values w_k * r_k into terms[kNumRewardTerms] and
// returns their sum.
double ComputeRewards(const RewardParams& params, const RewardInputs& in, double* terms);

// The unweighted errors e_k of the ten tracking terms (for tests and eval).
void TrackingErrors(const RewardInputs& in, double* errors);

}  // namespace heft

#include "heft/sim/env_config.h"

#include <algorithm>
#include <cmath>

#include <mujoco/mujoco.h>

#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"

namespace heft {
namespace {

void DefaultTracking(config::TrackingTerm* term, double weight, double sigma) {
  if (!term->has_weight()) term->set_weight(weight);
  if (!term->has_sigma()) term->set_sigma(sigma);
}

void DefaultPlain(config::PlainTerm* term, double weight) {
  if (!term->has_weight()) term->set_weight(weight);
}

void DefaultRange(config::Range* range, double lo, double hi) {
  if (!range->has_min()) range->set_min(lo);
  if (!range->has_max()) range->set_max(hi);
}

template <typename Repeated>
void DefaultSteps(Repeated* steps, std::initializer_list<int> values) {
  if (steps->empty()) {
    for (int v : values) steps->Add(v);
  }
}

}  // namespace

void ApplyEnvDefaults(config::EnvConfig* c) {
  auto* obs = c->mutable_observation();
  // L7.md §6: the deployed HEFT student's future/history steps (n = 14).
  DefaultSteps(obs->mutable_student_reference_steps(), {0, 1, 2, 3, 4, 6, 8, 10, 12, 16, -1, -2, -4, -8});
  // Teacher: longer look-ahead (no latency cost at training time).
  DefaultSteps(obs->mutable_teacher_reference_steps(),
               {0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 25, 30, -1, -2, -4, -8, -12, -16});
  DefaultSteps(obs->mutable_proprio_history_steps(), {0, 1, 2, 3, 4, 8, 12, 16, 20});
  c->mutable_observation_noise();

  // Table "Reward terms for training".
  auto* r = c->mutable_reward();
  DefaultTracking(r->mutable_root_position(), 0.5, 0.3);
  DefaultTracking(r->mutable_root_rotation(), 0.5, 0.4);
  DefaultTracking(r->mutable_root_linear_velocity(), 1.0, 1.0);
  DefaultTracking(r->mutable_root_angular_velocity(), 1.0, 3.0);
  DefaultTracking(r->mutable_keypoint_position(), 2.0, 0.3);
  DefaultTracking(r->mutable_keypoint_linear_velocity(), 1.0, 1.0);
  DefaultTracking(r->mutable_keypoint_rotation(), 2.0, 0.4);
  DefaultTracking(r->mutable_keypoint_angular_velocity(), 1.0, 3.0);
  DefaultTracking(r->mutable_joint_position(), 1.0, 0.5);
  DefaultTracking(r->mutable_joint_velocity(), 0.5, 3.0);
  DefaultPlain(r->mutable_survival(), 3.0);
  DefaultPlain(r->mutable_joint_velocity_regularizer(), 5e-4);
  DefaultPlain(r->mutable_action_rate_regularizer(), 0.02);
  DefaultPlain(r->mutable_reference_foot_air_time(), 5.0);
  DefaultPlain(r->mutable_dense_foot_contact(), 1.0);
  DefaultPlain(r->mutable_joint_position_limit(), 1.0);
  DefaultPlain(r->mutable_joint_torque_limit(), 0.01);

  c->mutable_termination();
  c->mutable_payload();
  c->mutable_reset();
  c->mutable_pd();

  auto* dr = c->mutable_randomization();
  DefaultRange(dr->mutable_friction_scale(), 0.5, 1.25);
  DefaultRange(dr->mutable_link_mass_scale(), 0.9, 1.1);
  DefaultRange(dr->mutable_root_com_offset_m(), -0.03, 0.03);
  DefaultRange(dr->mutable_kp_scale(), 0.9, 1.1);
  DefaultRange(dr->mutable_kd_scale(), 0.9, 1.1);
  DefaultRange(dr->mutable_armature_scale(), 0.9, 1.1);
  DefaultRange(dr->mutable_push_interval_s(), 3.0, 8.0);
}

void ApplyPhysicsConfig(const config::PhysicsConfig& physics, mjModel* model) {
  switch (physics.solver()) {
    case config::PhysicsConfig::MODEL: break;
    case config::PhysicsConfig::PGS: model->opt.solver = mjSOL_PGS; break;
    case config::PhysicsConfig::CG: model->opt.solver = mjSOL_CG; break;
    case config::PhysicsConfig::NEWTON: model->opt.solver = mjSOL_NEWTON; break;
  }
  if (physics.has_iterations()) model->opt.iterations = physics.iterations();
  if (physics.has_tolerance()) model->opt.tolerance = physics.tolerance();
}

void ValidateEnvConfig(const config::EnvConfig& c, const std::string& src) {
  auto fail_if = [&](bool bad, const char* field, double value, const char* expected) {
    if (bad) ThrowError("{}: field {}: value {}: expected {}", src, field, value, expected);
  };
  fail_if(c.physics().has_iterations() && (c.physics().iterations() < 1 || c.physics().iterations() > 10000),
          "physics.iterations", c.physics().iterations(), "1..10000");
  fail_if(c.physics().has_tolerance() && !(c.physics().tolerance() >= 0.0), "physics.tolerance",
          c.physics().tolerance(), ">= 0");
  fail_if(!(c.physics_dt() > 0.0), "physics_dt", c.physics_dt(), "> 0");
  fail_if(!(c.control_dt() >= c.physics_dt()), "control_dt", c.control_dt(), ">= physics_dt");
  const double ratio = c.control_dt() / c.physics_dt();
  fail_if(std::abs(ratio - std::round(ratio)) > 1e-6, "control_dt", c.control_dt(),
          "an integer multiple of physics_dt");
  fail_if(c.num_envs() < 1, "num_envs", c.num_envs(), ">= 1");
  fail_if(c.num_threads() < 1, "num_threads", c.num_threads(), ">= 1");

  const auto& obs = c.observation();
  auto check_steps = [&](const char* field, const google::protobuf::RepeatedField<int32_t>& steps,
                         bool need_zero, int sign) {
    if (steps.empty()) ThrowError("{}: field {}: must not be empty", src, field);
    int zeros = 0;
    for (int i = 0; i < steps.size(); ++i) {
      if (steps[i] == 0) ++zeros;
      if (sign > 0 && steps[i] < 0) {
        ThrowError("{}: field {}[{}]: value {}: expected >= 0 (steps back)", src, field, i, steps[i]);
      }
      for (int j = 0; j < i; ++j) {
        if (steps[j] == steps[i]) ThrowError("{}: field {}[{}]: value {} is repeated", src, field, i, steps[i]);
      }
    }
    if (need_zero && zeros != 1) {
      ThrowError("{}: field {}: must contain step 0 (the current frame) exactly once", src, field);
    }
  };
  check_steps("observation.student_reference_steps", obs.student_reference_steps(), true, 0);
  check_steps("observation.teacher_reference_steps", obs.teacher_reference_steps(), true, 0);
  check_steps("observation.proprio_history_steps", obs.proprio_history_steps(), false, 1);
  if (obs.teacher_proprio_history_steps_size() > 0) {
    check_steps("observation.teacher_proprio_history_steps", obs.teacher_proprio_history_steps(), false, 1);
  }
  fail_if(obs.teacher_previous_actions() < -1 || obs.teacher_previous_actions() > 64,
          "observation.teacher_previous_actions", obs.teacher_previous_actions(), "in [0, 64], or -1 (the student's)");
  fail_if(obs.previous_actions() < 0 || obs.previous_actions() > 64, "observation.previous_actions",
          obs.previous_actions(), "in [0, 64]");
  fail_if(obs.displacement_error_steps() < 0 || obs.displacement_error_steps() > 500,
          "observation.displacement_error_steps", obs.displacement_error_steps(), "in [0, 500] (0 = absent)");

  auto check_tracking = [&](const char* name, const config::TrackingTerm& t) {
    if (!(t.sigma() > 0.0)) {
      ThrowError("{}: field reward.{}.sigma: value {}: expected > 0", src, name, t.sigma());
    }
    if (!std::isfinite(t.weight())) {
      ThrowError("{}: field reward.{}.weight: value {}: expected a finite number", src, name, t.weight());
    }
  };
  const auto& r = c.reward();
  check_tracking("root_position", r.root_position());
  check_tracking("root_rotation", r.root_rotation());
  check_tracking("root_linear_velocity", r.root_linear_velocity());
  check_tracking("root_angular_velocity", r.root_angular_velocity());
  check_tracking("keypoint_position", r.keypoint_position());
  check_tracking("keypoint_linear_velocity", r.keypoint_linear_velocity());
  check_tracking("keypoint_rotation", r.keypoint_rotation());
  check_tracking("keypoint_angular_velocity", r.keypoint_angular_velocity());
  check_tracking("joint_position", r.joint_position());
  check_tracking("joint_velocity", r.joint_velocity());
  fail_if(!(r.soft_joint_limit_fraction() > 0 && r.soft_joint_limit_fraction() <= 1),
          "reward.soft_joint_limit_fraction", r.soft_joint_limit_fraction(), "in (0, 1]");
  fail_if(!(r.soft_torque_limit_fraction() > 0 && r.soft_torque_limit_fraction() <= 1),
          "reward.soft_torque_limit_fraction", r.soft_torque_limit_fraction(), "in (0, 1]");
  fail_if(!(r.foot_height_scale_m() > 0), "reward.foot_height_scale_m", r.foot_height_scale_m(), "> 0");
  fail_if(!(r.max_air_time_s() > 0), "reward.max_air_time_s", r.max_air_time_s(), "> 0");

  const auto& t = c.termination();
  fail_if(!(t.max_episode_s() > 0), "termination.max_episode_s", t.max_episode_s(), "> 0");
  fail_if(!(t.root_xy_error_m() >= 0), "termination.root_xy_error_m", t.root_xy_error_m(), ">= 0 (0 = off)");
  fail_if(!(c.action().scale_multiplier() > 0) || !std::isfinite(c.action().scale_multiplier()),
          "action.scale_multiplier", c.action().scale_multiplier(), "a finite number > 0");

  const auto& p = c.payload();
  fail_if(!(p.window_s() > 0), "payload.window_s", p.window_s(), "> 0");
  fail_if(!(p.global_cap_kg() >= 0 && p.global_cap_kg() <= 200), "payload.global_cap_kg",
          p.global_cap_kg(), "in [0, 200] kg");
  fail_if(!(p.full_scale_progress() > 0 && p.full_scale_progress() <= 1), "payload.full_scale_progress",
          p.full_scale_progress(), "in (0, 1]");
  fail_if(!(p.split_min() >= 0 && p.split_min() <= p.split_max() && p.split_max() <= 1),
          "payload.split_min", p.split_min(), "0 <= split_min <= split_max <= 1");
  fail_if(!(p.cone_deg() >= 0 && p.cone_deg() < 90), "payload.cone_deg", p.cone_deg(), "in [0, 90)");
  fail_if(p.transition_s() < 0, "payload.transition_s", p.transition_s(), ">= 0");
  fail_if(p.start_ramp_s() < 0, "payload.start_ramp_s", p.start_ramp_s(), ">= 0");
  fail_if(!(p.gravity() > 0), "payload.gravity", p.gravity(), "> 0 (m/s^2)");
  if (p.curriculum() == config::PayloadConfig::EPISODE && !p.caps_file().empty()) {
    ThrowError("{}: field payload.caps_file: value '{}': expected empty under payload.curriculum EPISODE (one "
               "global load per episode; window caps do not apply)", src, p.caps_file());
  }
  fail_if(p.fixed_load_kg() < 0 || p.fixed_load_kg() > 200, "payload.fixed_load_kg", p.fixed_load_kg(), "in [0, 200] kg");

  const auto& dr = c.randomization();
  auto check_range = [&](const char* field, const config::Range& range, double lo_bound) {
    if (!(range.min() <= range.max()) || range.min() < lo_bound) {
      ThrowError("{}: field randomization.{}: [{}, {}]: expected min <= max and min >= {}", src, field,
                 range.min(), range.max(), lo_bound);
    }
  };
  check_range("friction_scale", dr.friction_scale(), 0.0);
  check_range("link_mass_scale", dr.link_mass_scale(), 1e-3);
  check_range("root_com_offset_m", dr.root_com_offset_m(), -1.0);
  check_range("kp_scale", dr.kp_scale(), 0.0);
  check_range("kd_scale", dr.kd_scale(), 0.0);
  check_range("armature_scale", dr.armature_scale(), 0.0);
  check_range("push_interval_s", dr.push_interval_s(), 1e-3);
  fail_if(dr.max_action_delay_substeps() < 0 || dr.max_action_delay_substeps() >= ratio,
          "randomization.max_action_delay_substeps", dr.max_action_delay_substeps(),
          "in [0, substeps per control step)");

  const auto& dc = c.disturbance_curriculum();
  fail_if(!(dc.start_progress() >= 0 && dc.start_progress() <= 1), "disturbance_curriculum.start_progress",
          dc.start_progress(), "in [0, 1]");
  fail_if(!(dc.full_progress() >= dc.start_progress() && dc.full_progress() <= 1),
          "disturbance_curriculum.full_progress", dc.full_progress(), "in [start_progress, 1]");

  const auto& rs = c.reset();
  fail_if(rs.failure_weight_floor() < 0, "reset.failure_weight_floor", rs.failure_weight_floor(), ">= 0");
  fail_if(!(rs.failure_rate_decay() >= 0 && rs.failure_rate_decay() < 1), "reset.failure_rate_decay",
          rs.failure_rate_decay(), "in [0, 1)");
  fail_if(c.initial_progress() < 0 || c.initial_progress() > 1, "initial_progress", c.initial_progress(),
          "in [0, 1]");
}

void UsePaperTerminations(config::EnvConfig* config) { config->mutable_termination()->set_root_xy_error_m(0.0); }

double DisturbanceStrength(const config::DisturbanceCurriculum& c, double progress) {
  if (progress >= c.full_progress()) return 1.0;
  if (progress <= c.start_progress()) return 0.0;
  return (progress - c.start_progress()) / (c.full_progress() - c.start_progress());
}

config::EnvConfig LoadEnvConfig(const std::string& path) {
  auto c = LoadTextProto<config::EnvConfig>(path);
  if (!c.has_robot() || c.robot().empty()) ThrowError("{}: field robot: must name a RobotSpec file", path);
  c.set_robot(ResolveRelativeTo(path, c.robot()));
  if (c.payload().has_caps_file() && !c.payload().caps_file().empty()) {
    c.mutable_payload()->set_caps_file(ResolveRelativeTo(path, c.payload().caps_file()));
  }
  ApplyEnvDefaults(&c);
  ValidateEnvConfig(c, path);
  return c;
}

config::EnvConfig DefaultEnvConfig(const std::string& robot_spec_path) {
  config::EnvConfig c;
  c.set_robot(robot_spec_path);
  ApplyEnvDefaults(&c);
  ValidateEnvConfig(c, "<default env config>");
  return c;
}

int SubstepsPerControlStep(const config::EnvConfig& c) {
  return static_cast<int>(std::lround(c.control_dt() / c.physics_dt()));
}

}  // namespace heft

#include "heft/sim/randomization.h"

#include <algorithm>

#include "heft/common/error.h"

namespace heft {

void RandomizationState::Allocate(int num_joints) {
  kp_scale.assign(num_joints, 1.0);
  kd_scale.assign(num_joints, 1.0);
}

DomainRandomizer::DomainRandomizer(const config::RandomizationConfig& config, const RobotModel& robot)
    : config_(config), robot_(robot) {
  com_body_ = robot.root_body_id();
  if (config.has_com_body() && !config.com_body().empty()) {
    com_body_ = mj_name2id(robot.model(), mjOBJ_BODY, config.com_body().c_str());
    if (com_body_ < 0) {
      ThrowError("env config: field randomization.com_body: body '{}' does not exist in {}",
                 config.com_body(), robot.mjcf_path());
    }
  }
  mass_scale_.assign(robot.model()->nbody, 1.0);
}

void DomainRandomizer::Sample(Rng& rng, RandomizationState* s, double strength) {
  const int nq = robot_.num_joints();
  if (static_cast<int>(s->kp_scale.size()) != nq) s->Allocate(nq);
  const mjModel* base = robot_.model();
  if (!config_.enabled()) {
    // Nominal values, in place (no allocation).
    s->friction_scale = s->mass_ratio = s->armature_scale = 1.0;
    s->com_offset[0] = s->com_offset[1] = s->com_offset[2] = 0.0;
    s->action_delay_substeps = 0;
    std::fill(s->kp_scale.begin(), s->kp_scale.end(), 1.0);
    std::fill(s->kd_scale.begin(), s->kd_scale.end(), 1.0);
    std::fill(mass_scale_.begin(), mass_scale_.end(), 1.0);
    return;
  }
  // x = nominal + strength * (U(range) - nominal); at full strength the
  // draw itself (bit for bit what it was before the curriculum).
  auto toward = [&](double nominal, const config::Range& r) {
    const double u = rng.Uniform(r.min(), r.max());
    return strength >= 1.0 ? u : nominal + strength * (u - nominal);
  };
  auto scale = [&](const config::Range& r) { return toward(1.0, r); };
  auto offset = [&](const config::Range& r) { return toward(0.0, r); };
  s->friction_scale = scale(config_.friction_scale());
  double mass = 0, nominal = 0;
  for (int b = 0; b < base->nbody; ++b) {
    mass_scale_[b] = scale(config_.link_mass_scale());
    mass += base->body_mass[b] * mass_scale_[b];
    nominal += base->body_mass[b];
  }
  s->mass_ratio = nominal > 0 ? mass / nominal : 1.0;
  for (double& c : s->com_offset) c = offset(config_.root_com_offset_m());
  s->armature_scale = scale(config_.armature_scale());
  for (int j = 0; j < nq; ++j) {
    s->kp_scale[j] = scale(config_.kp_scale());
    s->kd_scale[j] = scale(config_.kd_scale());
  }
  const int delay = static_cast<int>(rng.UniformInt(config_.max_action_delay_substeps() + 1));
  s->action_delay_substeps = strength >= 1.0 ? delay : static_cast<int>(strength * delay);
}

void DomainRandomizer::Apply(const RandomizationState& s, const std::vector<double>& extra_damping,
                             mjModel* m) const {
  const mjModel* base = robot_.model();
  for (int g = 0; g < m->ngeom; ++g) {
    m->geom_friction[3 * g] = base->geom_friction[3 * g] * s.friction_scale;
  }
  for (int b = 0; b < m->nbody; ++b) {
    m->body_mass[b] = base->body_mass[b] * mass_scale_[b];
    for (int i = 0; i < 3; ++i) {
      m->body_inertia[3 * b + i] = base->body_inertia[3 * b + i] * mass_scale_[b];
      m->body_ipos[3 * b + i] = base->body_ipos[3 * b + i];
    }
  }
  for (int i = 0; i < 3; ++i) m->body_ipos[3 * com_body_ + i] += s.com_offset[i];
  // Subtree masses depend on body masses. The caller runs mj_setConst for
  // the remaining derived constants (inverse weights).
  for (int b = 0; b < m->nbody; ++b) m->body_subtreemass[b] = m->body_mass[b];
  for (int b = m->nbody - 1; b > 0; --b) m->body_subtreemass[m->body_parentid[b]] += m->body_subtreemass[b];
  for (int v = 0; v < m->nv; ++v) {
    m->dof_armature[v] = base->dof_armature[v] * s.armature_scale;
    m->dof_damping[v] = base->dof_damping[v];
  }
  const auto& dofs = robot_.joint_dof_adr();
  for (size_t j = 0; j < dofs.size() && j < extra_damping.size(); ++j) m->dof_damping[dofs[j]] += extra_damping[j];
}

}  // namespace heft

#include "heft/sim/observation_layout.h"

#include <algorithm>

#include <fmt/format.h>

#include "heft/common/error.h"

namespace heft {

int ObsLayout::Add(const std::string& name, int dim) {
  HEFT_CHECK(dim >= 0, "block {} has negative dim", name);
  HEFT_CHECK(!Has(name), "duplicate block {}", name);
  blocks_.push_back({name, dim, dim_});
  dim_ += dim;
  return blocks_.back().offset;
}

void ObsLayout::Append(const std::string& prefix, const ObsLayout& other) {
  for (const auto& b : other.blocks_) Add(prefix + b.name, b.dim);
}

const ObsBlock& ObsLayout::Get(const std::string& name) const {
  for (const auto& b : blocks_) {
    if (b.name == name) return b;
  }
  HEFT_CHECK(false, "no observation block named {}", name);
  return blocks_.front();
}

bool ObsLayout::Has(const std::string& name) const {
  return std::any_of(blocks_.begin(), blocks_.end(), [&](const ObsBlock& b) { return b.name == name; });
}

std::string ObsLayout::Describe() const {
  std::string out;
  for (const auto& b : blocks_) {
    if (!out.empty()) out += ", ";
    out += fmt::format("{}[{}]@{}", b.name, b.dim, b.offset);
  }
  return out;
}

std::string ObsLayout::Names() const {
  std::string out;
  for (const auto& b : blocks_) out += (out.empty() ? "" : ", ") + b.name;
  return out;
}

bool ObsLayout::operator==(const ObsLayout& other) const {
  if (dim_ != other.dim_ || blocks_.size() != other.blocks_.size()) return false;
  for (size_t i = 0; i < blocks_.size(); ++i) {
    if (blocks_[i].name != other.blocks_[i].name || blocks_[i].dim != other.blocks_[i].dim) return false;
  }
  return true;
}

void AddReferenceBlocks(const std::string& prefix, int h, int nq, ObsLayout* layout) {
  // Root position command: offsets in the reference root frame; the current
  // frame (step 0) is excluded.
  layout->Add(prefix + "root_pos_command", (h - 1) * 3);
  // Root orientation difference, 6D rotation.
  layout->Add(prefix + "root_rot_command", h * 6);
  layout->Add(prefix + "target_joint_pos", h * nq);
  layout->Add(prefix + "target_joint_diff", h * nq);
  layout->Add(prefix + "target_root_height", h);
  layout->Add(prefix + "target_gravity", h * 3);
}

namespace {

ObsLayout ActorLayout(const config::ObservationConfig& obs, int h, int hp, int previous_actions, int nq) {
  ObsLayout layout;
  if (obs.boot_indicator()) layout.Add("boot_indicator", 1);
  AddReferenceBlocks("", h, nq, &layout);
  layout.Add("gyro_history", hp * 3);
  layout.Add("gravity_history", hp * 3);
  layout.Add("joint_pos_history", hp * nq);
  layout.Add("joint_vel_history", hp * nq);
  layout.Add("previous_actions", previous_actions * nq);
  return layout;
}

}  // namespace

const google::protobuf::RepeatedField<int32_t>& TeacherHistorySteps(const config::ObservationConfig& obs) {
  return obs.teacher_proprio_history_steps_size() > 0 ? obs.teacher_proprio_history_steps()
                                                      : obs.proprio_history_steps();
}

int TeacherPreviousActions(const config::ObservationConfig& obs) {
  return obs.teacher_previous_actions() >= 0 ? obs.teacher_previous_actions() : obs.previous_actions();
}

std::vector<int> EncoderHiddenColumns(const EnvObsLayouts& layouts) {
  std::vector<int> columns;
  for (const ObsBlock& b : layouts.encoder_hidden) {
    for (int k = 0; k < b.dim; ++k) columns.push_back(b.offset + k);
  }
  return columns;
}

EnvObsLayouts BuildObsLayouts(const config::EnvConfig& config, int nq, int nk) {
  const auto& obs = config.observation();
  EnvObsLayouts out;
  out.student = ActorLayout(obs, obs.student_reference_steps_size(), obs.proprio_history_steps_size(),
                            obs.previous_actions(), nq);
  out.teacher = ActorLayout(obs, obs.teacher_reference_steps_size(), TeacherHistorySteps(obs).size(),
                            TeacherPreviousActions(obs), nq);

  // S_clean window on the teacher horizon, then S_priv.
  AddReferenceBlocks("clean_", obs.teacher_reference_steps_size(), nq, &out.privileged);
  out.privileged.Add("root_pos_error", 3);          // robot frame, clean ref - robot
  if (obs.displacement_error_steps() > 0) {
    out.privileged.Add("root_displacement_error", 3);  // robot frame, change of the above over N steps
  }
  out.privileged.Add("root_rot_error", 6);          // rot6d(q_robot^-1 q_clean)
  out.privileged.Add("keypoint_pos_error", nk * 3); // body-frame keypoints
  out.privileged.Add("root_lin_vel", 3);            // body frame (not measured on hardware)
  out.privileged.Add("foot_contact", 2);
  out.privileged.Add("payload_force", 6);           // left, right, body frame, per 100 N
  out.privileged.Add("payload_load", 2);            // total load, window cap (per 30 kg)
  out.privileged.Add("randomization", 7 + 2 * nq);  // friction, mass, com(3), armature, delay, kp(nq), kd(nq)

  out.critic.Append("actor/", out.teacher);
  out.critic.Append("priv/", out.privileged);
  out.critic.Add("critic/root_height", 1);
  out.critic.Add("critic/keypoint_height", nk);
  out.critic.Add("critic/keypoint_lin_vel_error", nk * 3);

  for (const std::string& name : obs.encoder_hidden_blocks()) {
    if (!out.privileged.Has(name)) {
      ThrowError("observation.encoder_hidden_blocks: '{}': not a privileged block (expected one of {})", name,
                 out.privileged.Names());
    }
    for (const ObsBlock& b : out.encoder_hidden) {
      if (b.name == name) ThrowError("observation.encoder_hidden_blocks: '{}' is listed twice", name);
    }
    out.encoder_hidden.push_back(out.privileged.Get(name));
  }
  return out;
}

}  // namespace heft

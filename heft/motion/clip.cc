#include "heft/motion/clip.h"

#include <cmath>

#include "heft/common/error.h"

namespace heft {

void Clip::Allocate(int frames) {
  num_frames = frames;
  const size_t t = static_cast<size_t>(frames);
  const size_t j = joint_names.size();
  const size_t b = body_names.size();
  root_pos.assign(t * 3, 0.0);
  root_quat.assign(t * 4, 0.0);
  for (size_t i = 0; i < t; ++i) root_quat[4 * i] = 1.0;
  root_lin_vel.assign(t * 3, 0.0);
  root_ang_vel.assign(t * 3, 0.0);
  joint_pos.assign(t * j, 0.0);
  joint_vel.assign(t * j, 0.0);
  body_pos.assign(t * b * 3, 0.0);
  body_quat.assign(t * b * 4, 0.0);
  body_lin_vel.assign(t * b * 3, 0.0);
  body_ang_vel.assign(t * b * 3, 0.0);
  foot_contact.assign(t * 2, 0);
}

void Clip::Validate() const {
  if (num_frames < 1) ThrowError("clip '{}': field num_frames: {} (need at least 1)", name, num_frames);
  if (!(fps > 0.0)) ThrowError("clip '{}': field fps: {} (must be > 0)", name, fps);
  const size_t t = static_cast<size_t>(num_frames);
  const size_t j = joint_names.size();
  const size_t b = body_names.size();
  auto check = [&](const char* field, const std::vector<double>& v, size_t expected) {
    if (v.size() != expected) {
      ThrowError("clip '{}': array {}: has {} values, expected {}", name, field, v.size(), expected);
    }
    for (size_t i = 0; i < v.size(); ++i) {
      if (!std::isfinite(v[i])) ThrowError("clip '{}': array {}: value {} at index {} is not finite", name, field, v[i], i);
    }
  };
  check("root_pos", root_pos, t * 3);
  check("root_quat", root_quat, t * 4);
  check("root_lin_vel", root_lin_vel, t * 3);
  check("root_ang_vel", root_ang_vel, t * 3);
  check("joint_pos", joint_pos, t * j);
  check("joint_vel", joint_vel, t * j);
  check("body_pos", body_pos, t * b * 3);
  check("body_quat", body_quat, t * b * 4);
  check("body_lin_vel", body_lin_vel, t * b * 3);
  check("body_ang_vel", body_ang_vel, t * b * 3);
  if (foot_contact.size() != t * 2) {
    ThrowError("clip '{}': array foot_contact: has {} values, expected {}", name, foot_contact.size(), t * 2);
  }
  for (size_t i = 0; i < t; ++i) {
    const double* q = &root_quat[4 * i];
    const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (std::abs(n - 1.0) > 1e-6) {
      ThrowError("clip '{}': array root_quat: frame {} has norm {} (expected unit quaternions)", name, i, n);
    }
  }
}

FrameView ClipFrame(const Clip& clip, int frame) {
  if (frame < 0) frame = 0;
  if (frame >= clip.num_frames) frame = clip.num_frames - 1;
  const size_t f = static_cast<size_t>(frame);
  const size_t j = clip.joint_names.size();
  const size_t b = clip.body_names.size();
  FrameView v;
  v.root_pos = &clip.root_pos[f * 3];
  v.root_quat = &clip.root_quat[f * 4];
  v.root_lin_vel = &clip.root_lin_vel[f * 3];
  v.root_ang_vel = &clip.root_ang_vel[f * 3];
  v.joint_pos = clip.joint_pos.data() + f * j;
  v.joint_vel = clip.joint_vel.data() + f * j;
  v.body_pos = &clip.body_pos[f * b * 3];
  v.body_quat = &clip.body_quat[f * b * 4];
  v.body_lin_vel = &clip.body_lin_vel[f * b * 3];
  v.body_ang_vel = &clip.body_ang_vel[f * b * 3];
  v.foot_contact = &clip.foot_contact[f * 2];
  return v;
}

}  // namespace heft

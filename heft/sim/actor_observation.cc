#include "heft/sim/actor_observation.h"

#include <algorithm>

#include "heft/common/error.h"
#include "heft/common/math.h"

namespace heft {

int MaxStep(const google::protobuf::RepeatedField<int32_t>& steps) {
  int m = 0;
  for (int s : steps) m = std::max(m, s);
  return m;
}

ReferenceOffsets ReferenceOffsets::From(const ObsLayout& l, const std::string& prefix) {
  ReferenceOffsets o;
  o.root_pos = l.Get(prefix + "root_pos_command").offset;
  o.root_rot = l.Get(prefix + "root_rot_command").offset;
  o.joint_pos = l.Get(prefix + "target_joint_pos").offset;
  o.joint_diff = l.Get(prefix + "target_joint_diff").offset;
  o.height = l.Get(prefix + "target_root_height").offset;
  o.gravity = l.Get(prefix + "target_gravity").offset;
  return o;
}

ActorOffsets ActorOffsets::From(const ObsLayout& l) {
  ActorOffsets o;
  o.boot = l.Has("boot_indicator") ? l.Get("boot_indicator").offset : -1;
  o.ref = ReferenceOffsets::From(l, "");
  o.gyro = l.Get("gyro_history").offset;
  o.gravity = l.Get("gravity_history").offset;
  o.joint_pos = l.Get("joint_pos_history").offset;
  o.joint_vel = l.Get("joint_vel_history").offset;
  o.previous_actions = l.Get("previous_actions").offset;
  return o;
}

void WriteReferenceObservation(const ReferenceFrames& frames, const google::protobuf::RepeatedField<int32_t>& steps,
                               const ReferenceOffsets& offsets, const double* robot_root_quat,
                               const double* measured_q, int nq, float* out) {
  const FrameView now = frames.At(0);
  const Quat r0_inv = QuatFromWxyz(now.root_quat).conjugate();
  const Vec3 p0 = Vec3From(now.root_pos);
  const Quat robot_inv = QuatFromWxyz(robot_root_quat).conjugate();

  float* pos = out + offsets.root_pos;
  float* rot = out + offsets.root_rot;
  float* jpos = out + offsets.joint_pos;
  float* jdiff = out + offsets.joint_diff;
  float* height = out + offsets.height;
  float* grav = out + offsets.gravity;
  int m = 0;
  for (int i = 0; i < steps.size(); ++i) {
    const FrameView f = frames.At(steps[i]);
    const Quat qf = QuatFromWxyz(f.root_quat);
    if (steps[i] != 0) {
      // R_ref(t)^T (p_ref(t+k) - p_ref(t))
      const Vec3 d = r0_inv * (Vec3From(f.root_pos) - p0);
      for (int c = 0; c < 3; ++c) pos[3 * m + c] = static_cast<float>(d[c]);
      ++m;
    }
    // rot6d(q_robot^-1 q_ref(t+k))
    Rot6d(robot_inv * qf, rot + 6 * i);
    for (int j = 0; j < nq; ++j) {
      jpos[i * nq + j] = static_cast<float>(f.joint_pos[j]);
      jdiff[i * nq + j] = static_cast<float>(f.joint_pos[j] - measured_q[j]);
    }
    height[i] = static_cast<float>(f.root_pos[2]);
    const Vec3 g = ProjectedGravity(qf);
    for (int c = 0; c < 3; ++c) grav[3 * i + c] = static_cast<float>(g[c]);
  }
}

void ProprioHistory::Init(int max_steps_back, int num_joints) {
  len_ = std::max(0, max_steps_back) + 1;
  nq_ = num_joints;
  width_ = 6 + 2 * nq_;
  head_ = 0;
  ring_.assign(static_cast<size_t>(len_) * width_, 0.0);
}

void ProprioHistory::Push(const double* gyro, const double* gravity, const double* q, const double* dq) {
  head_ = (head_ + 1) % len_;
  double* f = &ring_[static_cast<size_t>(head_) * width_];
  std::copy(gyro, gyro + 3, f);
  std::copy(gravity, gravity + 3, f + 3);
  std::copy(q, q + nq_, f + 6);
  std::copy(dq, dq + nq_, f + 6 + nq_);
}

void ProprioHistory::Fill(const double* gyro, const double* gravity, const double* q, const double* dq) {
  for (int i = 0; i < len_; ++i) Push(gyro, gravity, q, dq);
}

const double* ProprioHistory::Frame(int steps_back) const {
  const int back = std::clamp(steps_back, 0, len_ - 1);
  const int slot = (head_ - back + len_) % len_;
  return &ring_[static_cast<size_t>(slot) * width_];
}

void ActionHistory::Init(int length, int num_joints) {
  len_ = std::max(0, length);
  nq_ = num_joints;
  head_ = 0;
  ring_.assign(static_cast<size_t>(len_) * nq_, 0.0);
}

void ActionHistory::Clear() {
  std::fill(ring_.begin(), ring_.end(), 0.0);
  head_ = 0;
}

void ActionHistory::Push(const double* action) {
  if (len_ == 0) return;
  head_ = (head_ + 1) % len_;
  std::copy(action, action + nq_, ring_.begin() + static_cast<size_t>(head_) * nq_);
}

const double* ActionHistory::Get(int i) const {
  const int slot = (head_ - i % len_ + len_) % len_;
  return &ring_[static_cast<size_t>(slot) * nq_];
}

void WriteProprioObservation(const ProprioHistory& history, const ActionHistory& actions,
                             const google::protobuf::RepeatedField<int32_t>& hist, const ActorOffsets& offsets,
                             float* out) {
  WriteProprioObservation(history, actions, hist, actions.length(), offsets, out);
}

void WriteProprioObservation(const ProprioHistory& history, const ActionHistory& actions,
                             const google::protobuf::RepeatedField<int32_t>& hist, int num_actions,
                             const ActorOffsets& offsets, float* out) {
  HEFT_CHECK(num_actions >= 0 && num_actions <= actions.length(), "{} previous actions of {} held", num_actions,
             actions.length());
  const int nq = history.num_joints();
  float* gyro = out + offsets.gyro;
  float* grav = out + offsets.gravity;
  float* jpos = out + offsets.joint_pos;
  float* jvel = out + offsets.joint_vel;
  for (int i = 0; i < hist.size(); ++i) {
    const double* f = history.Frame(hist[i]);
    for (int c = 0; c < 3; ++c) {
      gyro[3 * i + c] = static_cast<float>(f[c]);
      grav[3 * i + c] = static_cast<float>(f[3 + c]);
    }
    for (int j = 0; j < nq; ++j) {
      jpos[i * nq + j] = static_cast<float>(f[6 + j]);
      jvel[i * nq + j] = static_cast<float>(f[6 + nq + j]);
    }
  }
  float* prev = out + offsets.previous_actions;
  for (int i = 0; i < num_actions; ++i) {
    const double* a = actions.Get(i);
    for (int j = 0; j < nq; ++j) prev[i * nq + j] = static_cast<float>(a[j]);
  }
}

}  // namespace heft

// The deployable actor observation (Table "Actor observation for the
// deployable student policy"; L7.md section 6 for the deployed layout),
// written by one piece of code for training (TrackingEnv) and deployment
// (heft/teleop's gateway), so the robot sees exactly what training saw.
//
// Blocks, per reference step k of `steps` (control steps relative to now):
//   root_pos_command   R_ref(t)^T (p_ref(t+k) - p_ref(t)), k != 0 only
//   root_rot_command   rot6d(q_robot^-1 q_ref(t+k))
//   target_joint_pos   q_ref(t+k)
//   target_joint_diff  q_ref(t+k) - q_measured
//   target_root_height z_ref(t+k)
//   target_gravity     gravity in the reference root frame at t+k
// then, per history step h: gyro, projected gravity, joint positions and
// velocities (measured), and the previous actions, newest first.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <google/protobuf/repeated_field.h>

#include "heft/motion/clip.h"
#include "heft/sim/observation_layout.h"

namespace heft {

// Offsets of the reference blocks of one stream within an observation.
struct ReferenceOffsets {
  int root_pos = 0, root_rot = 0, joint_pos = 0, joint_diff = 0, height = 0, gravity = 0;
  static ReferenceOffsets From(const ObsLayout& layout, const std::string& prefix);
};

// Block offsets resolved once, so the step path does no name lookups.
struct ActorOffsets {
  int boot = -1;  // -1 when the boot indicator is off
  ReferenceOffsets ref;
  int gyro = 0, gravity = 0, joint_pos = 0, joint_vel = 0, previous_actions = 0;
  static ActorOffsets From(const ObsLayout& layout);
};

// Reference frames relative to now: At(k) is the frame k control steps
// ahead (k < 0: behind). Implementations clamp to what they hold.
class ReferenceFrames {
 public:
  virtual ~ReferenceFrames() = default;
  virtual FrameView At(int offset) const = 0;
};

// A clip at frame `now` (ClipFrame clamps to the clip).
class ClipReferenceFrames final : public ReferenceFrames {
 public:
  ClipReferenceFrames(const Clip& clip, int now) : clip_(clip), now_(now) {}
  FrameView At(int offset) const override { return ClipFrame(clip_, now_ + offset); }

 private:
  const Clip& clip_;
  int now_;
};

// Writes the reference blocks for `steps` (see the header comment).
// `robot_root_quat`: the robot's measured root orientation (w x y z);
// `measured_q`: the joint positions the differences use.
void WriteReferenceObservation(const ReferenceFrames& frames, const google::protobuf::RepeatedField<int32_t>& steps,
                               const ReferenceOffsets& offsets, const double* robot_root_quat,
                               const double* measured_q, int num_joints, float* out);

// The measured proprioceptive history: one frame per control step of gyro
// (3), projected gravity (3), joint positions and velocities (nq each).
// Allocation-free after Init.
class ProprioHistory {
 public:
  // Room for frames up to `max_steps_back` control steps old.
  void Init(int max_steps_back, int num_joints);
  void Push(const double* gyro, const double* gravity, const double* q, const double* dq);
  // Pushes the same frame until every slot holds it (a reset).
  void Fill(const double* gyro, const double* gravity, const double* q, const double* dq);
  // The frame `steps_back` control steps old (0 = newest), clamped to the
  // oldest held. Layout: gyro[3], gravity[3], q[nq], dq[nq].
  const double* Frame(int steps_back) const;
  int num_joints() const { return nq_; }
  int length() const { return len_; }

 private:
  int len_ = 1, head_ = 0, nq_ = 0, width_ = 0;
  std::vector<double> ring_;
};

// The policy's applied actions, newest first. Allocation-free after Init.
class ActionHistory {
 public:
  void Init(int length, int num_joints);
  // All zeros (a reset).
  void Clear();
  void Push(const double* action);
  // The action `i` decisions ago (0 = the newest); i < length().
  const double* Get(int i) const;
  int length() const { return len_; }

 private:
  int len_ = 0, head_ = 0, nq_ = 0;
  std::vector<double> ring_;
};

// Writes the history blocks (gyro, gravity, joints for each of
// `history_steps`) and the previous actions (actions.length() of them).
void WriteProprioObservation(const ProprioHistory& history, const ActionHistory& actions,
                             const google::protobuf::RepeatedField<int32_t>& history_steps,
                             const ActorOffsets& offsets, float* out);
// The same with only the newest `num_actions` previous actions
// (<= actions.length()).
void WriteProprioObservation(const ProprioHistory& history, const ActionHistory& actions,
                             const google::protobuf::RepeatedField<int32_t>& history_steps, int num_actions,
                             const ActorOffsets& offsets, float* out);

// The largest entry of `steps` (0 if none is positive).
int MaxStep(const google::protobuf::RepeatedField<int32_t>& steps);

}  // namespace heft

// A reference motion clip in robot space: per-frame root pose, joint
// positions and velocities, and the keypoint bodies' world poses and
// velocities from forward kinematics. The motion pipeline builds the full
// library format on this type.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace heft {

// Frame-major arrays; all velocities are in the world frame.
struct Clip {
  std::string name;
  double fps = 50.0;
  int num_frames = 0;
  std::vector<std::string> joint_names;  // robot actuator order
  std::vector<std::string> body_names;   // keypoint bodies

  std::vector<double> root_pos;      // [T][3]
  std::vector<double> root_quat;     // [T][4] w x y z
  std::vector<double> root_lin_vel;  // [T][3]
  std::vector<double> root_ang_vel;  // [T][3]
  std::vector<double> joint_pos;     // [T][J]
  std::vector<double> joint_vel;     // [T][J]
  std::vector<double> body_pos;      // [T][B][3]
  std::vector<double> body_quat;     // [T][B][4]
  std::vector<double> body_lin_vel;  // [T][B][3]
  std::vector<double> body_ang_vel;  // [T][B][3]
  std::vector<uint8_t> foot_contact; // [T][2] left, right (1 = in contact)

  int num_joints() const { return static_cast<int>(joint_names.size()); }
  int num_bodies() const { return static_cast<int>(body_names.size()); }
  double duration_s() const { return num_frames > 1 ? (num_frames - 1) / fps : 0.0; }

  // Resizes every array for num_frames frames (joint and body names set).
  void Allocate(int frames);

  // Checks array sizes and finiteness. Throws heft::Error naming the clip,
  // the array and the first bad index.
  void Validate() const;
};

// A non-owning view of one frame of a clip, or of a robot's measured state,
// in the same layout. The reward and observation code reads both through it.
struct FrameView {
  const double* root_pos = nullptr;
  const double* root_quat = nullptr;
  const double* root_lin_vel = nullptr;
  const double* root_ang_vel = nullptr;
  const double* joint_pos = nullptr;
  const double* joint_vel = nullptr;
  const double* body_pos = nullptr;
  const double* body_quat = nullptr;
  const double* body_lin_vel = nullptr;
  const double* body_ang_vel = nullptr;
  const uint8_t* foot_contact = nullptr;
};

// View of frame `frame` (clamped to [0, num_frames - 1]).
FrameView ClipFrame(const Clip& clip, int frame);

}  // namespace heft

// A human (source-skeleton) motion: world-frame joint positions and
// orientations per frame, z-up, metres, after import and resampling. The
// retargeter maps it onto a robot.
#pragma once

#include <string>
#include <vector>

namespace heft {

struct HumanMotion {
  std::string name;
  double fps = 50.0;
  int num_frames = 0;
  std::vector<std::string> joint_names;
  std::vector<int> parents;            // -1 for the root
  std::vector<double> positions;       // [T][J][3] world, z-up, metres
  std::vector<double> rotations;       // [T][J][4] world orientation, w x y z

  int num_joints() const { return static_cast<int>(joint_names.size()); }
  // Index of a joint; -1 if absent.
  int JointIndex(const std::string& joint) const;
  const double* Position(int frame, int joint) const { return &positions[(static_cast<size_t>(frame) * num_joints() + joint) * 3]; }
  const double* Rotation(int frame, int joint) const { return &rotations[(static_cast<size_t>(frame) * num_joints() + joint) * 4]; }
};

}  // namespace heft

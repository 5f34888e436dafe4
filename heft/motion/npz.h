// The npz layout used by BeyondMimic/HEFT-style trackers, read and written
// with libzip: fps (scalar), joint_pos [T,J], joint_vel [T,J], body_pos_w
// [T,B,3], body_quat_w [T,B,4] (w x y z), body_lin_vel_w [T,B,3],
// body_ang_vel_w [T,B,3]; body 0 is the root. heft also writes joint_names
// and body_names (unicode arrays) and foot_contact [T,2] (uint8); readers
// accept files without them.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

// Writes `clip` (root as body 0, then the keypoint bodies) as float64
// arrays; body_names starts with `root_body_name` (the Clip does not know
// its root body; pass robot.spec().root_body() where a robot is at hand).
// Throws heft::Error naming the path if it cannot write.
void WriteNpz(const std::string& path, const Clip& clip, const std::string& root_body_name = "root");

// Reads an npz. Joint/body names come from the file, or from `robot` when
// the file has none (then the array shapes must match the robot). With a
// robot and names in the file, joints are reordered into the robot's
// actuator order and the robot's keypoint bodies are picked by name (so
// files holding all of a robot's bodies load too); a robot joint or
// keypoint the file lacks is an error. Without a robot and without names,
// names are "joint_<i>" / "body_<i>". A G1 file without names holding 29
// joints and 30 bodies (BeyondMimic's layout) is read in Isaac Lab's G1
// order or in the MJCF's, whichever its link positions fit (within 2 cm of
// heft's forward kinematics; neither or both is an error naming the arrays
// that would settle it): the joints permuted into the robot's order, the
// root from body 0, the keypoints by forward kinematics (logged). The clip's name is the file's stem;
// foot_contact, when absent, is labeled from the foot keypoints' heights and
// speeds as ComputeClipKinematics does (all zero without a robot). Throws
// heft::Error naming the file and the array on a missing array, a wrong
// shape or dtype, or a corrupt archive.
Clip ReadNpz(const std::string& path, const RobotModel* robot);

// One decoded .npy array: numeric dtypes as doubles, string dtypes as UTF-8.
struct NpyArray {
  // numpy dtype string: "<f8", "<f4", "|u1", "|b1", "<i4", "<i8", "<U<n>",
  // "|S<n>". SerializeNpy writes this dtype; "<U0" is widened as needed.
  std::string descr = "<f8";
  std::vector<int64_t> shape;        // empty for a 0-d scalar
  std::vector<double> values;        // numeric dtypes, C order
  std::vector<std::string> strings;  // string dtypes, C order

  bool is_string() const { return !descr.empty() && (descr[1] == 'U' || descr[1] == 'S'); }
  // Product of the shape (1 for a scalar).
  int64_t size() const;
  // "(T, J)" as numpy prints shapes.
  std::string ShapeString() const;
};

// Parses .npy bytes (format versions 1.0, 2.0 and 3.0). Throws heft::Error
// "<source_name>: ..." on a bad magic or header, fortran_order True, an
// unsupported dtype, or a data size that does not match the shape.
NpyArray ParseNpy(const std::string& bytes, const std::string& source_name);

// Encodes an array as .npy v1.0 (header padded to 64 bytes, newline-ended).
// Throws heft::Error on a dtype it cannot write or values that do not match
// the shape.
std::string SerializeNpy(const NpyArray& array);

// Arrays of an npz by name, without the ".npy" suffix.
using NpzArrays = std::map<std::string, NpyArray>;

// Reads every array of an npz. Throws heft::Error naming the path (and the
// array) if the archive cannot be opened, is corrupt, or holds a bad array.
NpzArrays ReadNpzArrays(const std::string& path);

// Writes arrays as an npz (replacing `path`). Throws heft::Error naming the
// path if it cannot.
void WriteNpzArrays(const std::string& path, const NpzArrays& arrays);

}  // namespace heft

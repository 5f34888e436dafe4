// `heft robot import`: a robot MJCF written for MuJoCo 3.x (MuJoCo
// Menagerie, unitree_mujoco) turned into one heft's MuJoCo 2.2.2 compiles,
// and a RobotSpec to fill in.
//
// What it translates (each listed in the report):
//   - joint actuatorfrcrange="lo hi" (3.x): the actuator on that joint gets
//     ctrlrange="lo hi" (when it has none) and the spec's torque limit; the
//     attribute is dropped, and so is actuatorfrclimited;
//   - default classes' actuatorfrcrange, for joints that name the class;
//   - the 3.x defaults 2.2.2 lacks: compiler autolimits="true" (3.x's
//     default) is written when the file does not set it;
//   - option integrator="implicitfast" (3.x) becomes "Euler" (heft's
//     stepping pipeline runs Euler);
//   - asset directories (compiler meshdir, texturedir, assetdir) are
//     rewritten relative to the output, so meshes (STL, OBJ) still load;
//   - a floor plane named "floor" is added when the world has none (heft's
//     contact labels and terminations need it).
// What it drops: jointactuatorfrc sensors (3.x), and any attribute or
// element MuJoCo 2.2.2 reports as unrecognized, found by compiling. An
// unrecognized element inside <actuator> is refused instead (dropping it
// would drop a motor), as is a file with no free joint.
//
// The spec: name, the MJCF, the free joint and its body, the joints in
// actuator order with their torque limits and armature from the compiled
// model, default and init poses from the "home" keyframe if there is one
// (else qpos0), the total mass, and an IMU site and head body when a
// site or body is named so. The fields only the user can know are listed
// in the spec's `todo` field (gains, action scales, keypoint, payload and
// foot bodies, the standing height, ...): RobotModel::Load refuses a spec
// while `todo` names anything.
#pragma once

#include <string>
#include <vector>

namespace heft {

struct MjcfImportReport {
  std::string mjcf_out, spec_out, report_out;
  std::vector<std::string> translated;  // one line per mapping made
  std::vector<std::string> dropped;     // one line per feature removed
  std::vector<std::string> todo;        // the spec fields left to fill
  int num_joints = 0;
  double total_mass_kg = 0;
  // The report as text (also written to report_out).
  std::string Describe() const;
};

// Imports `mjcf_path` into `out_dir` (created): <name>.xml, <name>.textproto
// and import_report.txt. `name` "" = the file's stem. Throws heft::Error
// naming the file (and element, attribute or value) when the file does not
// parse as XML, still does not compile after the translations, has no free
// joint or no actuators, or holds an unrecognized element under <actuator>.
MjcfImportReport ImportMjcf(const std::string& mjcf_path, const std::string& out_dir, const std::string& name = "");

}  // namespace heft

// What `heft view` draws, as data: the robot's MJCF primitive geoms (type,
// size, body, pose in the body frame) and tracks of per-frame world poses
// of every body, from forward kinematics of a clip's or a rollout's qpos,
// plus the payload and the window caps. SceneJson turns it into the JSON
// the viewer page reads (docs/architecture.md, "Viewer").
#pragma once

#include <string>
#include <vector>

#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

// One MJCF geom. Sizes are MuJoCo's geom_size (e.g. capsule: radius,
// half-length); pos/quat are in the body frame, quat w x y z.
struct ViewerGeom {
  std::string type;  // plane, sphere, capsule, ellipsoid, cylinder, box, mesh, ...
  int body = 0;
  int group = 0;
  double size[3] = {0, 0, 0};
  double pos[3] = {0, 0, 0};
  double quat[4] = {1, 0, 0, 0};
  float rgba[4] = {1, 1, 1, 1};
};

struct ViewerRobot {
  std::string name;
  std::vector<std::string> body_names;  // MuJoCo body order (0 = world)
  std::vector<ViewerGeom> geoms;        // every geom of the model, in order
  std::vector<int> payload_bodies;      // left, right (RobotSpec payload_bodies)
};

// Every geom of the robot's compiled model (model()->ngeom, world geoms
// such as the floor included) and its body names.
ViewerRobot ExportViewerRobot(const RobotModel& robot);

// Per-frame world poses of every body: [frames][nbody][3] and [frames][nbody][4].
struct ViewerTrack {
  std::string label;
  int frames = 0;
  int first_clip_frame = 0;  // clip frame of track frame 0
  std::vector<double> body_pos, body_quat;
  // Optional: world-frame force on each payload body [frames][2][3].
  std::vector<double> wrist_force;
  // Optional: the total two-hand load (kg) this track ran with.
  double load_kg = -1;
  bool completed = true;
};

// FK of qpos frames: root_pos [T][3], root_quat [T][4] (w x y z), joint_pos
// [T][J] in the robot's actuator order. Throws heft::Error naming `label`
// on sizes that disagree or non-finite values.
ViewerTrack TrackFromQpos(const RobotModel& robot, const std::string& label, const std::vector<double>& root_pos,
                          const std::vector<double>& root_quat, const std::vector<double>& joint_pos);

// FK of clip frames [first, first + count) (count < 0: to the end). Throws
// heft::Error naming the clip if its joint names differ from the robot's
// or the range is outside the clip.
ViewerTrack TrackFromClip(const RobotModel& robot, const Clip& clip, int first = 0, int count = -1);

// The caps of one motion's windows (Eq. window_load_sample's cap), or none.
struct ViewerCaps {
  bool present = false;
  std::string source;  // the caps file
  double window_s = 5.0;
  double global_cap_kg = 30.0;   // windows without a label
  std::vector<double> cap_kg;    // per window
};

struct ViewerScene {
  ViewerRobot robot;
  double fps = 50.0;
  std::string motion;
  // tracks[0] is the reference; the rest are rollouts.
  std::vector<ViewerTrack> tracks;
  ViewerCaps caps;
};

// The page's JSON: {"robot": {...}, "fps", "motion", "tracks": [...],
// "caps": {...} | null}. Numbers are written with 5 decimals (poses) and
// never as NaN (tracks are checked finite on construction).
std::string SceneJson(const ViewerScene& scene);

}  // namespace heft

// Retargeting a human motion to a robot: scaled keypoint IK on MuJoCo
// kinematics (damped least squares, warm-started frame to frame), joint
// limits respected, feet put on the ground (neither floating nor
// penetrating), foot contacts labeled.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "heft/motion.pb.h"
#include "heft/motion/clip.h"
#include "heft/motion/human_motion.h"
#include "heft/robot/robot_model.h"

namespace heft {

// How well a retargeted clip follows its source; all measured on the output
// clip (after the ground shift), every frame.
struct RetargetQuality {
  int frames = 0;
  // Mean over frames and pairs of |robot body origin - scaled source
  // target| (m); unweighted.
  double mean_keypoint_error_m = 0;
  // Deepest foot penetration below the floor over the clip (m, >= 0): the
  // lowest point of the foot bodies' collision geoms.
  double max_penetration_m = 0;
  // Highest lowest-foot-point of a foot labeled in contact (m, >= 0): a
  // floating contact foot shows here.
  double max_contact_float_m = 0;
  // Mean horizontal speed of feet labeled in contact (m/s): central
  // differences of the foot body origin.
  double foot_skate_mps = 0;
  // Frames x joints outside the joint range (must be 0).
  int joint_limit_violations = 0;
  // Frames x joints left at a limit by the IK (informative).
  int joint_limit_hits = 0;
  // Source-to-robot length scale used for the root and the legs.
  double scale = 1.0;
  // One line: every field with its unit.
  std::string Summary() const;
};

// Loads configs/retarget/*.textproto and checks each field on its own.
// Throws heft::Error "PATH: field pairs[i].source: ..." if the file does not
// parse, a pair lacks source or robot_body, a weight is negative, offset_m
// has neither 0 nor 3 values, a skeleton_joints entry is empty, or
// ik_iterations, ik_damping, posture_weight, scale or the contact
// thresholds are out of range. Whether the joints and
// bodies exist is checked by Retarget().
config::RetargetConfig LoadRetargetConfig(const std::string& path);

// The retarget map for `human`'s skeleton onto robot `robot_name`: the one
// of `maps_dir`/*_to_<robot_name>.textproto whose source_root, every
// pair's source and every skeleton_joints entry are joints of `human` (BVH
// end sites count, as <parent>_end). Sets *chosen to the map's path. Throws heft::Error when
// none fits (listing the skeleton's joints, each known map's skeleton with
// the joints it lacks, and where the map format is documented,
// docs/motion_library.md), when more than one fits (listing them), or when
// a map's robot field is not `robot_name`. With `robot`, a map fits only if
// the skeleton's hierarchy agrees with the robot's under it too: for any
// two pairs on different joints and bodies, one robot body is an ancestor
// of the other exactly when its source joint is an ancestor of the other's
// (a skeleton with the right names in another tree, e.g. a knee named as
// an ankle or an arm hung under a foot, does not fit).
config::RetargetConfig PickRetargetConfig(const HumanMotion& human, const std::string& robot_name,
                                          const std::string& maps_dir, std::string* chosen,
                                          const RobotModel* robot = nullptr);

// Retargets `human` onto `robot`; the clip has the human motion's fps and
// frame count, keypoints and velocities from ComputeClipKinematics and the
// retargeter's own foot-contact labels.
//
// Targets. s = config.scale, or (0) the ratio of the robot's to the
// source's leg length (sum of the distances between the mapped leg bodies
// from hip to ankle, both sides averaged; robot at its init pose, source
// averaged over frames). Leg pairs (robot bodies on the path from the root
// to a foot body, or below a foot) follow s times the source relative to
// the source hip of their side, from where the robot's pelvis puts its own
// hip; the root target is placed so that the robot's hip centre lands on s
// times the source hip centre, oriented like the source root joint. Every
// other pair is chained from its nearest mapped source ancestor (else the
// root) with its own scale (robot distance / mean source distance), so
// arms, neck and head follow the source's bone directions at the robot's
// own lengths. A pair's offset_m (source root heading frame) is part of its
// target, so pairs chained from it move with it.
//
// IK. Per frame, damped least squares over the whole qpos (free root and
// hinges) with mj_jacBody for the mapped bodies: weighted position errors,
// the root orientation, a posture pull to the init pose and ik_damping.
// Warm-started from the previous frame; stops when the step is below 1e-5
// or after ik_iterations (5x for the first frame). Joints that would leave
// their range are held at the limit for that step (the rest re-solved), so
// no output value is ever outside the range. When a pair stays more than
// 6 cm off, the joints above it are reset to the init pose and solved again
// (escapes an arm folded over a limit); the lower-cost solution is kept.
//
// Ground and contacts. Pass 1 (above) labels a foot in contact when its
// lowest collision point is within contact_height_m of the ground reference
// (the lowest foot point within +-0.5 s) and its body moves slower than
// contact_speed_mps horizontally, and shifts each frame's root height so
// the lowest contact foot touches z = 0 (no contact: shift interpolated).
// Pass 2 re-solves every frame with those targets moved onto the floor and,
// for contact feet, the foot held flat, its lowest point on z = 0 and its
// xy at the mean of its contact segment (re-anchored after 5 cm of drift).
// A last per-frame shift puts the lowest contact foot exactly on z = 0 and
// never lets any foot point go below it.
//
// Throws heft::Error naming the config field if a pair's source joint or
// robot body does not exist, config.robot names another robot, a field is
// out of range (as LoadRetargetConfig), a foot body has no collision geoms
// or the motion has no frames. `progress` (may be empty) is called after
// each frame of each pass with (steps done, 2 x frames). `quality` may be
// null. Thread-safe: the robot is only read.
Clip Retarget(const RobotModel& robot, const HumanMotion& human, const config::RetargetConfig& config,
              RetargetQuality* quality, const std::function<void(int, int)>& progress = {});

// Online retargeting for teleoperation: the same damped least-squares
// keypoint IK as Retarget() (joint limits respected, posture pull to the
// init pose), solved one live frame at a time and warm-started from the
// previous solution. Targets are robot bodies with world positions and
// optional orientations (VR trackers mapped onto the robot); no ground
// pass (a live frame has no future to label contacts from).
struct TrackerTarget {
  int body = -1;  // robot body id
  double pos[3] = {0, 0, 0};
  double quat[4] = {1, 0, 0, 0};  // w x y z; used when has_orientation
  bool has_orientation = false;
  double position_weight = 1.0;
  double orientation_weight = 0.1;
};

struct OnlineRetargetOptions {
  int iterations = 6;  // per frame (5x for the first after Reset)
  double damping = 1e-3;
  double posture_weight = 1e-3;
};

class OnlineRetargeter {
 public:
  // Throws heft::Error naming the option if iterations < 1 or a weight is
  // negative or not finite.
  OnlineRetargeter(std::shared_ptr<const RobotModel> robot, const OnlineRetargetOptions& options);
  ~OnlineRetargeter();
  OnlineRetargeter(const OnlineRetargeter&) = delete;
  OnlineRetargeter& operator=(const OnlineRetargeter&) = delete;

  // The next Solve starts from the init pose (standing at the origin).
  void Reset();
  // Moves the solution toward `targets` (bodies must be valid ids);
  // returns the iterations used. Allocation-free after the first call with
  // as many targets.
  int Solve(const std::vector<TrackerTarget>& targets);

  // The solution: root position (3), root orientation (w x y z) and the
  // joint positions in RobotSpec order.
  const double* root_pos() const;
  const double* root_quat() const;
  const double* joint_pos() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace heft

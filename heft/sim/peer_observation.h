// A peer's tracking policy's deployment and observation, next to heft's own
// (actor_observation.h): the ONNX MLPs other stacks export (BeyondMimic's
// mjlab and Isaac Lab exports, unitree_rl_mjlab's G1 mimic policy) with
// their deployment parameters, from a deploy.yaml beside the model
// (unitree_rl_lab / unitree_rl_mjlab) or from the ONNX metadata
// (BeyondMimic). One writer serves `heft eval --policy PEER.onnx`
// (heft/eval/peer_policy.h, heft's sim state) and teleop_gateway
// (heft/teleop/gateway.h, the robot's measured state and the live
// reference). The action mapping is the peer's: q* = offset + scale * a, PD
// with the peer's kp/kd.
//
// Observation terms (BeyondMimic's names and the mjlab/Isaac Lab ones),
// each `history_length` frames oldest first, times its scale:
//   command / motion_command   the reference joint positions and velocities
//                              at the current frame (2 x joints)
//   motion_anchor_pos_b        the reference anchor's position in the
//                              robot anchor's frame (3)
//   motion_anchor_ori_b        the reference anchor's orientation relative
//                              to the robot anchor's, as the first two
//                              columns of its rotation matrix, row by row
//                              (R00, R01, R10, R11, R20, R21) (6)
//   base_lin_vel, base_ang_vel the root's velocities in its own frame (3)
//   projected_gravity          gravity in the root's frame (3)
//   joint_pos / joint_pos_rel  q - default_joint_pos (joints)
//   joint_vel / joint_vel_rel  dq (joints)
//   actions / last_action      the previous raw action (joints)
// The reference is the raw stream (what a deployed policy sees); both
// anchor poses (BeyondMimic's anchor: torso_link) come from forward
// kinematics on the robot's model: of the reference frame, and of the
// measured root pose and joints. The joint order must be the RobotSpec's: a
// deploy.yaml's joint_ids_map must be the identity (heft's G1 order is the
// SDK's motor order) and named joints must match by name.
#pragma once

#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"

namespace heft {

struct PeerObservationTerm {
  std::string name;  // as given (an alias resolves to one kind)
  int frame_dim = 0;
  int history = 1;
  std::vector<float> scale;  // frame_dim values (1 if absent)
};

struct PeerDeployment {
  std::string source;  // the deploy.yaml, or "ONNX FILE metadata_props"
  std::vector<double> stiffness, damping, default_joint_pos, action_scale, action_offset;
  double action_clip = std::numeric_limits<double>::infinity();
  double control_dt = 0.02;
  std::string anchor_body = "torso_link";
  std::vector<PeerObservationTerm> terms;
  // Whether joint names (the deploy.yaml's or the ONNX metadata's) were
  // checked against the robot's.
  bool joints_named = false;
  int observation_dim() const;
  // The joint target of raw action `a` for joint j: offset + scale * clip(a).
  double JointTarget(int j, double a) const;
};

// What the deployment is checked against: the graph's widths and metadata
// (heft/rl/onnx_policy.h's OnnxMlpPolicy gives them).
struct PeerGraph {
  std::string path;  // the ONNX file, for errors
  int observation_dim = 0;
  int action_dim = 0;
  std::map<std::string, std::string> metadata;
};

// Reads the deployment of `graph` for `robot`: from `deploy_yaml` when it
// is not empty, else from the ONNX metadata (joint_names, joint_stiffness,
// joint_damping, default_joint_pos, action_scale, observation_names,
// anchor_body_name). Throws heft::Error naming the file and field: a joint
// order other than the robot's (the joints named), an unknown observation
// term (the supported ones listed), a list of the wrong length, observation
// widths that do not sum to the graph's input, an anchor body the robot
// lacks, joints that nothing names (a deploy.yaml's joint_names '.*' and no
// joint_names metadata). With both a deploy.yaml and joint_names metadata,
// both are checked.
PeerDeployment LoadPeerDeployment(const std::string& deploy_yaml, const PeerGraph& graph, const RobotModel& robot);

// The robot with the peer's gains, action scales, default pose (the action
// offset) and action clip in its spec: heft's env then applies
// q* = offset + scale * clip(a) with the peer's PD.
std::shared_ptr<const RobotModel> PeerRobot(const RobotModel& robot, const PeerDeployment& deployment);

// The measured state the terms read, in the RobotSpec's joint order. A
// free joint's convention: world-frame linear velocity, body-frame angular.
struct PeerState {
  const double* root_pos = nullptr;      // world; null: not estimated
  const double* root_quat = nullptr;     // wxyz, world
  const double* root_lin_vel = nullptr;  // world; null: not estimated
  const double* root_ang_vel = nullptr;  // body frame (the gyro)
  const double* joint_pos = nullptr;
  const double* joint_vel = nullptr;
};

// One episode's (or one engagement's) observation writer: term histories
// and the previous action.
class PeerObservation {
 public:
  PeerObservation(std::shared_ptr<const RobotModel> robot, PeerDeployment deployment);
  ~PeerObservation();
  PeerObservation(const PeerObservation&) = delete;
  PeerObservation& operator=(const PeerObservation&) = delete;

  const PeerDeployment& deployment() const { return d_; }
  int dim() const { return static_cast<int>(obs_.size()); }
  // The terms that read the base's world position or linear velocity
  // (motion_anchor_pos_b, base_lin_vel), comma-separated; "" if none. A
  // robot without state estimation cannot feed them.
  std::string TermsNeedingBaseEstimate() const;

  // The next Build starts an episode: no previous action, and every term's
  // history filled with that frame.
  void Reset();
  // This control step's observation from `state` and the reference's
  // current frame (root pose, joint positions and velocities). Throws
  // heft::Error if a term needs what `state` lacks.
  const float* Build(const PeerState& state, const FrameView& reference);
  // The policy's raw output this step: what actions/last_action read next.
  void SetLastAction(const float* action);

 private:
  class Kinematics;
  void CurrentFrame(const PeerState& state, const FrameView& reference);
  void PushHistory();

  std::shared_ptr<const RobotModel> robot_;
  PeerDeployment d_;
  std::vector<int> kinds_;  // of d_.terms, resolved once
  std::unique_ptr<Kinematics> kinematics_;
  std::vector<float> last_action_, frame_, obs_;
  std::vector<std::vector<float>> history_;  // per term, oldest first
  bool history_filled_ = false;
};

}  // namespace heft

// A peer's tracking policy run in heft's sim: an ONNX MLP (heft/rl/
// onnx_policy.h) exported by another stack, with its deployment parameters
// from a deploy.yaml beside it (unitree_rl_lab / unitree_rl_mjlab) or from
// the ONNX metadata (BeyondMimic). heft builds the peer's observation from
// its own robot state and reference clip, and runs the peer's action
// mapping and gains: q* = offset + scale * a, PD with the peer's kp/kd.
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
// The reference is the raw stream (what a deployed policy sees); the anchor
// body (BeyondMimic: torso_link) comes from forward kinematics of the
// reference frame on the robot's model. The joint order must be the
// RobotSpec's: a deploy.yaml's joint_ids_map must be the identity (heft's
// G1 order is the SDK's motor order) and named joints must match by name.
#pragma once

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "heft/eval/policy.h"
#include "heft/rl/onnx_policy.h"

namespace heft {

struct PeerObservationTerm {
  std::string name;  // as given (an alias resolves to one kind)
  int frame_dim = 0;
  int history = 1;
  std::vector<float> scale;  // frame_dim values (1 if absent)
};

struct PeerDeployment {
  std::string source;  // the deploy.yaml, or "ONNX FILE metadata"
  std::vector<double> stiffness, damping, default_joint_pos, action_scale, action_offset;
  double action_clip = std::numeric_limits<double>::infinity();
  double control_dt = 0.02;
  std::string anchor_body = "torso_link";
  std::vector<PeerObservationTerm> terms;
  // Whether joint names (the deploy.yaml's or the ONNX metadata's) were
  // checked against the robot's.
  bool joints_named = false;
  int observation_dim() const;
};

// Reads the deployment of `onnx` (read from `onnx_path`) for `robot`: from
// `deploy_yaml` when it is not empty, else from the ONNX metadata
// (joint_names, joint_stiffness, joint_damping, default_joint_pos,
// action_scale, observation_names, anchor_body_name). Throws heft::Error
// naming the file and field: a joint order other than the robot's (the
// joints named), an unknown observation term (the supported ones listed),
// a list of the wrong length, observation widths that do not sum to the
// graph's input, an anchor body the robot lacks, joints that nothing names
// (a deploy.yaml's joint_names '.*' and no joint_names metadata). With both
// a deploy.yaml and joint_names metadata, both are checked.
PeerDeployment LoadPeerDeployment(const std::string& deploy_yaml, const OnnxMlpPolicy& onnx,
                                  const std::string& onnx_path, const RobotModel& robot);

// The robot with the peer's gains, action scales, default pose (the action
// offset) and action clip in its spec: heft's env then applies
// q* = offset + scale * clip(a) with the peer's PD.
std::shared_ptr<const RobotModel> PeerRobot(const RobotModel& robot, const PeerDeployment& deployment);

struct PeerEval {
  std::unique_ptr<EvalPolicy> policy;        // kind "peer"
  std::shared_ptr<const RobotModel> robot;   // PeerRobot: the env must use it
};

// `heft eval --policy PEER.onnx [--deploy deploy.yaml]`: the policy and the
// robot to run it on. Its env config is `env_config` (heft's tracking env:
// the paper's terminations) with the default-pose action offset, scale
// multiplier 1 and the peer's control rate.
PeerEval LoadPeerEval(const std::string& onnx_path, const std::string& deploy_yaml, const RobotModel& robot,
                      const config::EnvConfig& env_config);

}  // namespace heft

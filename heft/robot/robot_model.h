// A robot: its RobotSpec (configs/robots/*.textproto) validated against its
// compiled MJCF, with the index maps the simulator needs. Immutable after
// Load(); safe to share across threads.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <mujoco/mujoco.h>

#include "heft/robot.pb.h"

namespace heft {

class RobotModel {
 public:
  // Loads `spec_path`, compiles the MJCF it names and checks them against
  // each other. Throws heft::Error naming the file, field and value on: a
  // malformed spec; an MJCF that fails to compile or compiles with warnings;
  // a body, site or joint the spec names that the MJCF lacks; a joint order
  // that differs from the MJCF actuator order; torque limits or armature
  // that differ from the MJCF.
  static std::shared_ptr<const RobotModel> Load(const std::string& spec_path);

  // Same, from an already parsed spec; `spec_path` is used for messages and
  // to resolve the MJCF path.
  static std::shared_ptr<const RobotModel> FromSpec(const config::RobotSpec& spec,
                                                    const std::string& spec_path);

  // The same robot on another MJCF of it (a sim-to-sim check: the vendor's
  // model, another solver or contact setting): `robot`'s spec with its
  // MJCF replaced and, per joint, the actuator name, armature and torque
  // limit read from `mjcf_path` (they are that model's physics). Throws
  // heft::Error naming `mjcf_path` and the joints when its actuated joints
  // are not the spec's, by name and in order (the joints named at each
  // differing index), and as FromSpec does otherwise (a keypoint body,
  // site or foot the spec names that the MJCF lacks).
  static std::shared_ptr<const RobotModel> OnOtherMjcf(const RobotModel& robot, const std::string& mjcf_path);

  ~RobotModel();
  RobotModel(const RobotModel&) = delete;
  RobotModel& operator=(const RobotModel&) = delete;

  const config::RobotSpec& spec() const { return spec_; }
  const std::string& name() const { return spec_.name(); }
  const std::string& spec_path() const { return spec_path_; }
  const std::string& mjcf_path() const { return mjcf_path_; }
  // The compiled model as loaded (never modified).
  const mjModel* model() const { return model_; }

  int num_joints() const { return static_cast<int>(joint_qpos_adr_.size()); }
  int num_keypoints() const { return static_cast<int>(keypoint_body_ids_.size()); }

  // Per actuated joint, in spec (= MJCF actuator) order.
  const std::vector<int>& joint_ids() const { return joint_ids_; }
  const std::vector<int>& joint_qpos_adr() const { return joint_qpos_adr_; }
  const std::vector<int>& joint_dof_adr() const { return joint_dof_adr_; }
  const std::vector<int>& actuator_ids() const { return actuator_ids_; }
  const std::vector<double>& default_pos() const { return default_pos_; }
  const std::vector<double>& init_pos() const { return init_pos_; }
  const std::vector<double>& kp() const { return kp_; }
  const std::vector<double>& kd() const { return kd_; }
  const std::vector<double>& action_scale() const { return action_scale_; }
  const std::vector<double>& torque_limit() const { return torque_limit_; }
  const std::vector<double>& joint_lower() const { return joint_lower_; }
  const std::vector<double>& joint_upper() const { return joint_upper_; }
  const std::vector<std::string>& joint_names() const { return joint_names_; }

  int root_body_id() const { return root_body_id_; }
  int root_qpos_adr() const { return root_qpos_adr_; }
  int root_dof_adr() const { return root_dof_adr_; }
  int imu_site_id() const { return imu_site_id_; }
  int head_body_id() const { return head_body_id_; }
  const std::vector<int>& keypoint_body_ids() const { return keypoint_body_ids_; }
  const std::vector<std::string>& keypoint_names() const { return keypoint_names_; }
  // Left, right.
  const std::vector<int>& payload_body_ids() const { return payload_body_ids_; }
  const std::vector<int>& foot_body_ids() const { return foot_body_ids_; }
  // Indices into keypoint_body_ids() of the termination keypoints.
  const std::vector<int>& termination_keypoints() const { return termination_keypoints_; }
  // Index into keypoint_body_ids() of each foot body (left, right).
  const std::vector<int>& foot_keypoints() const { return foot_keypoints_; }
  int floor_geom_id() const { return floor_geom_id_; }
  double total_mass() const;

 private:
  RobotModel() = default;

  config::RobotSpec spec_;
  std::string spec_path_;
  std::string mjcf_path_;
  mjModel* model_ = nullptr;

  std::vector<std::string> joint_names_;
  std::vector<int> joint_ids_, joint_qpos_adr_, joint_dof_adr_, actuator_ids_;
  std::vector<double> default_pos_, init_pos_, kp_, kd_, action_scale_, torque_limit_;
  std::vector<double> joint_lower_, joint_upper_;
  int root_body_id_ = -1, root_qpos_adr_ = -1, root_dof_adr_ = -1;
  int imu_site_id_ = -1, head_body_id_ = -1, floor_geom_id_ = -1;
  std::vector<int> keypoint_body_ids_, payload_body_ids_, foot_body_ids_;
  std::vector<std::string> keypoint_names_;
  std::vector<int> termination_keypoints_, foot_keypoints_;
};

// Compiles an MJCF file. Throws heft::Error "PATH: <mujoco message>" if it
// fails, and also if MuJoCo emitted any warning while compiling.
mjModel* CompileMjcfOrThrow(const std::string& path);

// Whether actuator `a` of `m` is a plain motor (fixed gain 1, no bias, no
// activation dynamics, gear 1): its control is the joint torque, as heft's
// PD torque is applied, and its ctrlrange is the torque limit.
bool IsPlainMotor(const mjModel* m, int a);

// Where `names` (another file's joints, in its order) differ from
// `robot`'s, index by index: "i: 'theirs' where <robot> has 'ours'" joined
// by "; ", at most `max_listed` of them (then "; ..."); a missing name reads
// "(none)". *differing (may be null) receives how many indices differ. ""
// when they agree.
std::string JointOrderDifferences(const RobotModel& robot, const std::vector<std::string>& names, int max_listed,
                                  int* differing);

// Same, from an XML string (e.g. inline test models); `source_name` names it.
mjModel* CompileMjcfStringOrThrow(const std::string& xml, const std::string& source_name);

}  // namespace heft

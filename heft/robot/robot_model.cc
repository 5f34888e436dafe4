#include "heft/robot/robot_model.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <mutex>

#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"

namespace heft {
namespace {

// MuJoCo reports warnings through one global callback. While a thread
// compiles a model it captures them; otherwise they go to the log.
thread_local std::string* g_captured_warnings = nullptr;

void WarningHandler(const char* message) {
  if (g_captured_warnings != nullptr) {
    if (!g_captured_warnings->empty()) *g_captured_warnings += "; ";
    *g_captured_warnings += message;
    return;
  }
  GetLogger("mujoco")->warn("{}", message);
}

void InstallWarningHandler() {
  static std::once_flag once;
  std::call_once(once, [] { mju_user_warning = WarningHandler; });
}

class CaptureWarnings {
 public:
  CaptureWarnings() {
    InstallWarningHandler();
    g_captured_warnings = &text_;
  }
  ~CaptureWarnings() { g_captured_warnings = nullptr; }
  const std::string& text() const { return text_; }

 private:
  std::string text_;
};

mjModel* CheckCompiled(mjModel* model, const char* error, const CaptureWarnings& warnings,
                       const std::string& source) {
  if (model == nullptr) ThrowError("{}: MJCF does not compile: {}", source, error);
  if (!warnings.text().empty() || error[0] != '\0') {
    mj_deleteModel(model);
    ThrowError("{}: MJCF compiled with warnings: {}{}", source, warnings.text(), error);
  }
  return model;
}

int BodyIdOrThrow(const mjModel* m, const std::string& spec_path, const std::string& field,
                  const std::string& name, const std::string& mjcf) {
  const int id = mj_name2id(m, mjOBJ_BODY, name.c_str());
  if (id < 0) ThrowError("{}: field {}: body '{}' does not exist in {}", spec_path, field, name, mjcf);
  return id;
}

}  // namespace

mjModel* CompileMjcfOrThrow(const std::string& path) {
  CaptureWarnings warnings;
  char error[1024] = "";
  mjModel* model = mj_loadXML(path.c_str(), nullptr, error, sizeof(error));
  return CheckCompiled(model, error, warnings, path);
}

mjModel* CompileMjcfStringOrThrow(const std::string& xml, const std::string& source_name) {
  CaptureWarnings warnings;
  mjVFS vfs;
  mj_defaultVFS(&vfs);
  const std::string file = "model.xml";
  if (mj_makeEmptyFileVFS(&vfs, file.c_str(), static_cast<int>(xml.size())) != 0) {
    ThrowError("{}: cannot stage MJCF in memory", source_name);
  }
  const int index = mj_findFileVFS(&vfs, file.c_str());
  std::memcpy(vfs.filedata[index], xml.data(), xml.size());
  char error[1024] = "";
  mjModel* model = mj_loadXML(file.c_str(), &vfs, error, sizeof(error));
  mj_deleteVFS(&vfs);
  return CheckCompiled(model, error, warnings, source_name);
}

bool IsPlainMotor(const mjModel* m, int a) {
  return m->actuator_gaintype[a] == mjGAIN_FIXED && m->actuator_gainprm[a * mjNGAIN] == 1 &&
         m->actuator_biastype[a] == mjBIAS_NONE && m->actuator_dyntype[a] == mjDYN_NONE &&
         m->actuator_gear[6 * a] == 1;
}

std::string JointOrderDifferences(const RobotModel& robot, const std::vector<std::string>& names, int max_listed,
                                  int* differing) {
  const auto& ours = robot.joint_names();
  std::string listed;
  int count = 0;
  for (size_t i = 0; i < std::max(names.size(), ours.size()); ++i) {
    const std::string theirs = i < names.size() ? names[i] : "(none)";
    const std::string mine = i < ours.size() ? ours[i] : "(none)";
    if (theirs == mine) continue;
    if (++count <= max_listed) {
      listed += fmt::format("{}{}: '{}' where {} has '{}'", listed.empty() ? "" : "; ", i, theirs, robot.name(), mine);
    }
  }
  if (count > max_listed) listed += "; ...";
  if (differing != nullptr) *differing = count;
  return listed;
}

std::shared_ptr<const RobotModel> RobotModel::OnOtherMjcf(const RobotModel& robot, const std::string& mjcf_path) {
  const std::string mjcf = std::filesystem::absolute(mjcf_path).lexically_normal().string();
  mjModel* m = CompileMjcfOrThrow(mjcf);
  config::RobotSpec spec = robot.spec();
  // Its actuated joints, in actuator order, against the spec's.
  std::vector<std::string> actuated;
  for (int i = 0; i < m->nu; ++i) {
    const char* name = m->actuator_trntype[i] == mjTRN_JOINT && m->actuator_trnid[2 * i] >= 0
                           ? mj_id2name(m, mjOBJ_JOINT, m->actuator_trnid[2 * i])
                           : nullptr;
    actuated.push_back(m->actuator_trntype[i] != mjTRN_JOINT ? "(an actuator not on a joint)"
                       : name != nullptr                      ? name
                                                              : "(unnamed)");
  }
  int mismatches = 0;
  const std::string differ = JointOrderDifferences(robot, actuated, 6, &mismatches);
  const int nu = m->nu;
  std::string problem;  // the first actuator heft cannot drive, if any
  if (mismatches == 0) {
    for (int i = 0; i < spec.joints_size() && problem.empty(); ++i) {
      auto* js = spec.mutable_joints(i);
      const char* name = mj_id2name(m, mjOBJ_ACTUATOR, i);
      const int jid = m->actuator_trnid[2 * i];
      if (name == nullptr) {
        problem = fmt::format("the actuator of joint '{}' has no name (a RobotSpec names its actuators)", js->name());
      } else if (!IsPlainMotor(m, i)) {
        problem = fmt::format("actuator '{}' (joint '{}') is not a plain motor (gain 1, no bias, no activation "
                              "dynamics, gear 1): heft applies its PD torque as the control", name, js->name());
      } else if (!m->actuator_ctrllimited[i]) {
        problem = fmt::format("actuator '{}' (joint '{}') has no ctrlrange (the torque limit)", name, js->name());
      } else {
        js->set_actuator(name);
        js->set_armature(m->dof_armature[m->jnt_dofadr[jid]]);
        js->set_torque_limit_nm(m->actuator_ctrlrange[2 * i + 1]);
      }
    }
  }
  mj_deleteModel(m);
  if (mismatches > 0) {
    ThrowError("{}: its actuated joints differ from {}'s RobotSpec ({} actuators, {} spec joints, {} differing): {}",
               mjcf, robot.name(), nu, spec.joints_size(), mismatches, differ);
  }
  if (!problem.empty()) ThrowError("{}: {}", mjcf, problem);
  spec.set_mjcf(mjcf);
  return FromSpec(spec, robot.spec_path());
}

RobotModel::~RobotModel() {
  if (model_ != nullptr) mj_deleteModel(model_);
}

double RobotModel::total_mass() const {
  double mass = 0.0;
  for (int b = 0; b < model_->nbody; ++b) mass += model_->body_mass[b];
  return mass;
}

std::shared_ptr<const RobotModel> RobotModel::Load(const std::string& spec_path) {
  return FromSpec(LoadTextProto<config::RobotSpec>(spec_path), spec_path);
}

std::shared_ptr<const RobotModel> RobotModel::FromSpec(const config::RobotSpec& spec,
                                                       const std::string& spec_path) {
  std::shared_ptr<RobotModel> robot(new RobotModel());
  robot->spec_ = spec;
  robot->spec_path_ = spec_path;
  const std::string& sp = spec_path;

  if (spec.todo_size() > 0) {
    std::string fields;
    for (const auto& t : spec.todo()) fields += (fields.empty() ? "" : ", ") + t;
    ThrowError("{}: field todo: still to fill in: {} (fill each, then delete its todo line)", sp, fields);
  }
  if (spec.name().empty()) ThrowError("{}: field name: must not be empty", sp);
  if (spec.mjcf().empty()) ThrowError("{}: field mjcf: must name the robot's MJCF file", sp);
  robot->mjcf_path_ = ResolveRelativeTo(spec_path, spec.mjcf());
  robot->model_ = CompileMjcfOrThrow(robot->mjcf_path_);
  const mjModel* m = robot->model_;
  const std::string& mjcf = robot->mjcf_path_;

  if (m->opt.integrator != mjINT_EULER) {
    ThrowError("{}: option integrator: heft's stepping pipeline needs Euler", mjcf);
  }

  // Floating base.
  robot->root_body_id_ = BodyIdOrThrow(m, sp, "root_body", spec.root_body(), mjcf);
  const int root_joint = mj_name2id(m, mjOBJ_JOINT, spec.root_joint().c_str());
  if (root_joint < 0 || m->jnt_type[root_joint] != mjJNT_FREE ||
      m->jnt_bodyid[root_joint] != robot->root_body_id_) {
    ThrowError("{}: field root_joint: '{}' is not a free joint on body '{}' in {}", sp,
               spec.root_joint(), spec.root_body(), mjcf);
  }
  robot->root_qpos_adr_ = m->jnt_qposadr[root_joint];
  robot->root_dof_adr_ = m->jnt_dofadr[root_joint];

  robot->imu_site_id_ = mj_name2id(m, mjOBJ_SITE, spec.imu_site().c_str());
  if (robot->imu_site_id_ < 0) {
    ThrowError("{}: field imu_site: site '{}' does not exist in {}", sp, spec.imu_site(), mjcf);
  }

  // Joints: the spec lists them in MJCF actuator order.
  if (spec.joints_size() != m->nu) {
    ThrowError("{}: field joints: {} joints listed but {} has {} actuators", sp,
               spec.joints_size(), mjcf, m->nu);
  }
  for (int i = 0; i < spec.joints_size(); ++i) {
    const auto& js = spec.joints(i);
    const std::string field = fmt::format("joints[{}]", i);
    const int jid = mj_name2id(m, mjOBJ_JOINT, js.name().c_str());
    if (jid < 0) {
      ThrowError("{}: field {}.name: joint '{}' does not exist in {}", sp, field, js.name(), mjcf);
    }
    if (m->jnt_type[jid] != mjJNT_HINGE) {
      ThrowError("{}: field {}.name: joint '{}' is not a hinge in {}", sp, field, js.name(), mjcf);
    }
    const int aid = mj_name2id(m, mjOBJ_ACTUATOR, js.actuator().c_str());
    if (aid < 0) {
      ThrowError("{}: field {}.actuator: actuator '{}' does not exist in {}", sp, field,
                 js.actuator(), mjcf);
    }
    if (aid != i || m->actuator_trnid[2 * aid] != jid) {
      const int driven = m->actuator_trnid[2 * i];
      ThrowError(
          "{}: field {}.name: joint-order mismatch: spec has '{}' at index {}, but {} actuator {} "
          "('{}') drives joint '{}'",
          sp, field, js.name(), i, mjcf, i, mj_id2name(m, mjOBJ_ACTUATOR, i),
          driven >= 0 ? mj_id2name(m, mjOBJ_JOINT, driven) : "?");
    }
    const double lo = m->actuator_ctrlrange[2 * aid];
    const double hi = m->actuator_ctrlrange[2 * aid + 1];
    if (!m->actuator_ctrllimited[aid] || std::abs(hi - js.torque_limit_nm()) > 1e-6 ||
        std::abs(lo + js.torque_limit_nm()) > 1e-6) {
      ThrowError("{}: field {}.torque_limit_nm: {} but {} actuator '{}' has ctrlrange [{}, {}]", sp,
                 field, js.torque_limit_nm(), mjcf, js.actuator(), lo, hi);
    }
    const int dof = m->jnt_dofadr[jid];
    if (std::abs(m->dof_armature[dof] - js.armature()) > 1e-9) {
      ThrowError("{}: field {}.armature: {} but {} joint '{}' has armature {}", sp, field,
                 js.armature(), mjcf, js.name(), m->dof_armature[dof]);
    }
    if (!(js.kp() > 0.0) || !(js.kd() >= 0.0)) {
      ThrowError("{}: field {}.kp/kd: gains must be kp > 0, kd >= 0 (got kp {}, kd {})", sp, field,
                 js.kp(), js.kd());
    }
    if (!(js.action_scale() > 0.0)) {
      ThrowError("{}: field {}.action_scale: must be > 0 (got {})", sp, field, js.action_scale());
    }
    if (!m->jnt_limited[jid]) {
      ThrowError("{}: field {}.name: joint '{}' has no range in {}", sp, field, js.name(), mjcf);
    }
    const double init = js.has_init_pos() ? js.init_pos() : js.default_pos();
    const double jlo = m->jnt_range[2 * jid], jhi = m->jnt_range[2 * jid + 1];
    if (js.default_pos() < jlo || js.default_pos() > jhi) {
      ThrowError("{}: field {}.default_pos: {} is outside the joint range [{}, {}]", sp, field,
                 js.default_pos(), jlo, jhi);
    }
    if (init < jlo || init > jhi) {
      ThrowError("{}: field {}.init_pos: {} is outside the joint range [{}, {}]", sp, field, init,
                 jlo, jhi);
    }
    robot->joint_names_.push_back(js.name());
    robot->joint_ids_.push_back(jid);
    robot->joint_qpos_adr_.push_back(m->jnt_qposadr[jid]);
    robot->joint_dof_adr_.push_back(dof);
    robot->actuator_ids_.push_back(aid);
    robot->default_pos_.push_back(js.default_pos());
    robot->init_pos_.push_back(init);
    robot->kp_.push_back(js.kp());
    robot->kd_.push_back(js.kd());
    robot->action_scale_.push_back(js.action_scale());
    robot->torque_limit_.push_back(js.torque_limit_nm());
    robot->joint_lower_.push_back(jlo);
    robot->joint_upper_.push_back(jhi);
  }

  // Bodies.
  if (spec.keypoint_bodies_size() == 0) ThrowError("{}: field keypoint_bodies: must not be empty", sp);
  for (int i = 0; i < spec.keypoint_bodies_size(); ++i) {
    robot->keypoint_body_ids_.push_back(BodyIdOrThrow(
        m, sp, fmt::format("keypoint_bodies[{}]", i), spec.keypoint_bodies(i), mjcf));
    robot->keypoint_names_.push_back(spec.keypoint_bodies(i));
  }
  if (spec.payload_bodies_size() != 2) {
    ThrowError("{}: field payload_bodies: expected 2 (left, right wrist-roll links), got {}", sp,
               spec.payload_bodies_size());
  }
  for (int i = 0; i < 2; ++i) {
    robot->payload_body_ids_.push_back(BodyIdOrThrow(
        m, sp, fmt::format("payload_bodies[{}]", i), spec.payload_bodies(i), mjcf));
  }
  if (spec.foot_bodies_size() != 2) {
    ThrowError("{}: field foot_bodies: expected 2 (left, right), got {}", sp, spec.foot_bodies_size());
  }
  auto keypoint_index = [&](const std::string& field, const std::string& name) {
    for (size_t k = 0; k < robot->keypoint_names_.size(); ++k) {
      if (robot->keypoint_names_[k] == name) return static_cast<int>(k);
    }
    ThrowError("{}: field {}: '{}' is not one of keypoint_bodies", sp, field, name);
  };
  for (int i = 0; i < 2; ++i) {
    const std::string field = fmt::format("foot_bodies[{}]", i);
    robot->foot_body_ids_.push_back(BodyIdOrThrow(m, sp, field, spec.foot_bodies(i), mjcf));
    robot->foot_keypoints_.push_back(keypoint_index(field, spec.foot_bodies(i)));
  }
  robot->head_body_id_ = BodyIdOrThrow(m, sp, "head_body", spec.head_body(), mjcf);
  for (int i = 0; i < spec.termination_keypoints_size(); ++i) {
    robot->termination_keypoints_.push_back(
        keypoint_index(fmt::format("termination_keypoints[{}]", i), spec.termination_keypoints(i)));
  }
  robot->floor_geom_id_ = mj_name2id(m, mjOBJ_GEOM, "floor");
  if (robot->floor_geom_id_ < 0) ThrowError("{}: the MJCF needs a geom named 'floor'", mjcf);
  if (!(spec.action_clip() > 0.0)) {
    ThrowError("{}: field action_clip: must be > 0 (got {})", sp, spec.action_clip());
  }
  return robot;
}

}  // namespace heft

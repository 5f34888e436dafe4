#include "heft/eval/peer_policy.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <sstream>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/rl/deployable_policy.h"
#include "heft/robot/robot_state.h"

namespace heft {
namespace {

enum class TermKind {
  kCommand,
  kAnchorPos,
  kAnchorOri,
  kBaseLinVel,
  kBaseAngVel,
  kProjectedGravity,
  kJointPos,
  kJointVel,
  kLastAction
};

struct TermInfo {
  TermKind kind;
  int dim_per_joint;  // joints * this, plus `fixed`
  int fixed;
};

const std::map<std::string, TermInfo>& KnownTerms() {
  static const std::map<std::string, TermInfo> terms = {
      {"command", {TermKind::kCommand, 2, 0}},
      {"motion_command", {TermKind::kCommand, 2, 0}},
      {"motion_anchor_pos_b", {TermKind::kAnchorPos, 0, 3}},
      {"motion_anchor_ori_b", {TermKind::kAnchorOri, 0, 6}},
      {"base_lin_vel", {TermKind::kBaseLinVel, 0, 3}},
      {"base_ang_vel", {TermKind::kBaseAngVel, 0, 3}},
      {"projected_gravity", {TermKind::kProjectedGravity, 0, 3}},
      {"joint_pos", {TermKind::kJointPos, 1, 0}},
      {"joint_pos_rel", {TermKind::kJointPos, 1, 0}},
      {"joint_vel", {TermKind::kJointVel, 1, 0}},
      {"joint_vel_rel", {TermKind::kJointVel, 1, 0}},
      {"actions", {TermKind::kLastAction, 1, 0}},
      {"last_action", {TermKind::kLastAction, 1, 0}},
  };
  return terms;
}

std::string KnownTermNames() {
  std::string s;
  for (const auto& [name, info] : KnownTerms()) s += (s.empty() ? "" : ", ") + name;
  return s;
}

PeerObservationTerm MakeTerm(const std::string& name, int joints, const std::string& where) {
  const auto it = KnownTerms().find(name);
  if (it == KnownTerms().end()) {
    ThrowError("{}: observation term '{}' is not supported (heft builds {})", where, name, KnownTermNames());
  }
  PeerObservationTerm t;
  t.name = name;
  t.frame_dim = it->second.dim_per_joint * joints + it->second.fixed;
  t.scale.assign(t.frame_dim, 1.0f);
  return t;
}

std::vector<std::string> SplitCsv(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

std::vector<double> CsvNumbers(const std::string& s, const std::string& where) {
  std::vector<double> out;
  for (const std::string& item : SplitCsv(s)) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (*end != '\0' || !std::isfinite(v)) ThrowError("{}: '{}' is not a number", where, item);
    out.push_back(v);
  }
  return out;
}

void CheckLength(const std::vector<double>& v, int joints, const std::string& where) {
  if (static_cast<int>(v.size()) != joints) {
    ThrowError("{}: {} values; the robot has {} joints", where, v.size(), joints);
  }
}

void CheckJointNames(const std::vector<std::string>& names, const RobotModel& robot, const std::string& where) {
  if (names == robot.joint_names()) return;
  ThrowError("{}: the joint order differs from {}'s RobotSpec ({} joints against {}): {}", where, robot.name(),
             names.size(), robot.num_joints(),
             JointOrderDifferences(robot, names, std::numeric_limits<int>::max(), nullptr));
}

// A YAML list of numbers, or one number for every joint.
std::vector<double> YamlNumbers(const YAML::Node& n, int count, const std::string& where) {
  std::vector<double> out;
  try {
    if (n.IsScalar()) {
      out.assign(count, n.as<double>());
    } else if (n.IsSequence()) {
      for (const auto& x : n) out.push_back(x.as<double>());
    } else {
      ThrowError("{}: expected a number or a list of numbers", where);
    }
  } catch (const YAML::Exception& e) {
    ThrowError("{}: {}", where, e.what());
  }
  if (static_cast<int>(out.size()) != count) ThrowError("{}: {} values; expected {}", where, out.size(), count);
  for (double v : out) {
    if (!std::isfinite(v)) ThrowError("{}: a value is not finite", where);
  }
  return out;
}

PeerDeployment FromYamlChecked(const std::string& path, const RobotModel& robot) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    ThrowError("{}: {}", path, e.what());
  }
  if (!root.IsMap()) ThrowError("{}: expected a mapping at the top", path);
  const int nj = robot.num_joints();
  PeerDeployment d;
  d.source = path;
  auto field = [&](const char* name) {
    const YAML::Node n = root[name];
    if (!n) ThrowError("{}: field {}: missing", path, name);
    return n;
  };
  if (const YAML::Node map = root["joint_ids_map"]) {
    const std::vector<double> ids = YamlNumbers(map, nj, path + ": field joint_ids_map");
    for (int i = 0; i < nj; ++i) {
      if (ids[i] != i) {
        ThrowError("{}: field joint_ids_map: entry {} is {}; heft runs policies in {}'s joint order (the SDK's "
                   "motor order), so the map must be the identity",
                   path, i, ids[i], robot.name());
      }
    }
  }
  try {
    if (root["step_dt"]) d.control_dt = root["step_dt"].as<double>();
  } catch (const YAML::Exception& e) {
    ThrowError("{}: field step_dt: {}", path, e.what());
  }
  d.stiffness = YamlNumbers(field("stiffness"), nj, path + ": field stiffness");
  d.damping = YamlNumbers(field("damping"), nj, path + ": field damping");
  d.default_joint_pos = YamlNumbers(field("default_joint_pos"), nj, path + ": field default_joint_pos");
  const YAML::Node action = field("actions")["JointPositionAction"];
  if (!action) ThrowError("{}: field actions.JointPositionAction: missing (heft runs joint-position actions)", path);
  d.action_scale = YamlNumbers(action["scale"] ? action["scale"] : YAML::Node(1.0), nj,
                               path + ": field actions.JointPositionAction.scale");
  d.action_offset = action["offset"] ? YamlNumbers(action["offset"], nj, path + ": field actions.JointPositionAction.offset")
                                     : d.default_joint_pos;
  if (action["clip"] && !action["clip"].IsNull()) {
    ThrowError("{}: field actions.JointPositionAction.clip: {}: per-joint action bounds are not supported", path,
               YAML::Dump(action["clip"]));
  }
  if (const YAML::Node names = action["joint_names"]) {
    std::vector<std::string> list;
    for (const auto& n : names) list.push_back(n.as<std::string>());
    // ".*" (all joints, in the articulation's order) says nothing to check.
    if (!(list.size() == 1 && list[0] == ".*")) {
      CheckJointNames(list, robot, path + ": field actions.JointPositionAction.joint_names");
      d.joints_named = true;
    }
  }
  if (const YAML::Node anchor = root["anchor_body_name"]) d.anchor_body = anchor.as<std::string>();
  const YAML::Node obs = field("observations");
  if (!obs.IsMap()) ThrowError("{}: field observations: expected a mapping of terms", path);
  for (const auto& kv : obs) {
    const std::string name = kv.first.as<std::string>();
    const std::string where = fmt::format("{}: field observations.{}", path, name);
    PeerObservationTerm t = MakeTerm(name, nj, path + ": field observations");
    const YAML::Node& term = kv.second;
    if (term.IsMap()) {
      if (term["history_length"] && !term["history_length"].IsNull()) {
        // 0 (mjlab's default) and 1 both mean the current frame alone.
        const int h = term["history_length"].as<int>();
        if (h < 0) ThrowError("{}.history_length: {}: expected >= 0", where, h);
        t.history = std::max(h, 1);
      }
      if (term["scale"] && !term["scale"].IsNull()) {
        const std::vector<double> s = YamlNumbers(term["scale"], t.frame_dim, where + ".scale");
        t.scale.assign(s.begin(), s.end());
      }
      if (term["clip"] && !term["clip"].IsNull()) {
        ThrowError("{}.clip: observation clipping is not supported", where);
      }
    }
    d.terms.push_back(std::move(t));
  }
  return d;
}

// yaml-cpp's conversion errors (a scalar where a map is expected, a word
// where a number is) carry the line and column; the file is added here.
PeerDeployment FromYaml(const std::string& path, const RobotModel& robot) {
  try {
    return FromYamlChecked(path, robot);
  } catch (const YAML::Exception& e) {
    if (e.mark.is_null()) ThrowError("{}: {}", path, e.msg);
    ThrowError("{}: line {}, column {}: {}", path, e.mark.line + 1, e.mark.column + 1, e.msg);
  }
}

PeerDeployment FromMetadata(const OnnxMlpPolicy& onnx, const std::string& onnx_path, const RobotModel& robot) {
  const int nj = robot.num_joints();
  PeerDeployment d;
  d.source = onnx_path + " metadata_props";
  auto get = [&](const char* key) -> const std::string& {
    const auto it = onnx.metadata.find(key);
    if (it == onnx.metadata.end()) {
      ThrowError("{}: metadata_props '{}': missing (give the policy's deploy.yaml with --deploy)", onnx_path, key);
    }
    return it->second;
  };
  auto numbers = [&](const char* key) {
    const std::string where = fmt::format("{}: metadata_props '{}'", onnx_path, key);
    std::vector<double> v = CsvNumbers(get(key), where);
    if (v.size() == 1) v.assign(nj, v[0]);
    CheckLength(v, nj, where);
    return v;
  };
  CheckJointNames(SplitCsv(get("joint_names")), robot, onnx_path + ": metadata_props 'joint_names'");
  d.joints_named = true;
  d.stiffness = numbers("joint_stiffness");
  d.damping = numbers("joint_damping");
  d.default_joint_pos = numbers("default_joint_pos");
  d.action_scale = numbers("action_scale");
  d.action_offset = d.default_joint_pos;
  if (onnx.metadata.count("anchor_body_name")) d.anchor_body = onnx.metadata.at("anchor_body_name");
  for (const std::string& name : SplitCsv(get("observation_names"))) {
    d.terms.push_back(MakeTerm(name, nj, onnx_path + ": metadata_props 'observation_names'"));
  }
  return d;
}

// The reference frame's anchor pose: forward kinematics of the frame's root
// and joints on a scratch copy of the robot's model.
class ReferenceKinematics {
 public:
  ReferenceKinematics(const RobotModel& robot, int anchor_body)
      : robot_(robot), anchor_(anchor_body), data_(mj_makeData(robot.model())) {}
  ~ReferenceKinematics() { mj_deleteData(data_); }
  ReferenceKinematics(const ReferenceKinematics&) = delete;
  ReferenceKinematics& operator=(const ReferenceKinematics&) = delete;

  void AnchorPose(const FrameView& f, Vec3* pos, Quat* quat) {
    WriteRobotQpos(robot_, f.root_pos, f.root_quat, f.joint_pos, data_);
    mj_kinematics(robot_.model(), data_);
    *pos = Vec3From(data_->xpos + 3 * anchor_);
    *quat = QuatFromWxyz(data_->xquat + 4 * anchor_);
  }

 private:
  const RobotModel& robot_;
  int anchor_;
  mjData* data_;
};

class PeerEvalPolicy : public EvalPolicy {
 public:
  PeerEvalPolicy(DeployablePolicy policy, PeerDeployment deployment, std::shared_ptr<const RobotModel> robot,
                 int anchor_body)
      : policy_(std::move(policy)), d_(std::move(deployment)), robot_(std::move(robot)), anchor_(anchor_body) {
    kind_ = "peer";
    for (const auto& t : d_.terms) kinds_.push_back(KnownTerms().at(t.name).kind);
  }

  void Act(const VectorEnv& env, float* actions) override {
    const int n = env.num_envs(), nj = env.num_joints();
    HEFT_CHECK(nj == policy_.action_dim());
    if (static_cast<int>(envs_.size()) != n) {
      envs_.clear();
      for (int i = 0; i < n; ++i) envs_.push_back(std::make_unique<PerEnv>(*robot_, anchor_, nj, d_));
    }
    for (int i = 0; i < n; ++i) {
      PerEnv& e = *envs_[i];
      const TrackingEnv& te = env.env(i);
      // The first step of an episode: no previous action, no history.
      if (te.episode_step() == 0) {
        std::fill(e.last_action.begin(), e.last_action.end(), 0.0f);
        e.history_filled = false;
      }
      CurrentFrame(env, te, &e);
      PushHistory(&e);
      float* a = actions + static_cast<size_t>(i) * nj;
      policy_.Act(e.obs.data(), a);
      std::copy(a, a + nj, e.last_action.begin());
    }
  }

  void SetManifest(const config::CheckpointManifest& m) { manifest_ = m; }

 private:
  struct PerEnv {
    PerEnv(const RobotModel& robot, int anchor, int nj, const PeerDeployment& d)
        : kinematics(robot, anchor), last_action(nj, 0.0f) {
      int width = 0, total = 0;
      for (const auto& t : d.terms) {
        width += t.frame_dim;
        total += t.frame_dim * t.history;
      }
      frame.assign(width, 0.0f);
      obs.assign(total, 0.0f);
      history.resize(d.terms.size());
      for (size_t k = 0; k < d.terms.size(); ++k) history[k].assign(d.terms[k].history * d.terms[k].frame_dim, 0.0f);
    }
    ReferenceKinematics kinematics;
    std::vector<float> last_action, frame, obs;
    std::vector<std::vector<float>> history;  // per term, oldest first
    bool history_filled = false;
  };

  // This control step's value of every term (unscaled, then scaled).
  void CurrentFrame(const VectorEnv& env, const TrackingEnv& te, PerEnv* e) const {
    const int nj = env.num_joints();
    const RobotModel& robot = *robot_;
    const mjData* data = te.data();
    const auto& motion = (*env.shared().motions)[te.motion()];
    const Clip& raw = *motion.raw;
    const FrameView ref = ClipFrame(raw, std::min(te.frame(), raw.num_frames - 1));
    const int root_q = robot.root_qpos_adr(), root_v = robot.root_dof_adr();
    const Quat root_quat = QuatFromWxyz(data->qpos + root_q + 3);
    const Vec3 robot_anchor_pos = Vec3From(data->xpos + 3 * anchor_);
    const Quat robot_anchor_quat = QuatFromWxyz(data->xquat + 4 * anchor_);
    Vec3 ref_anchor_pos = Vec3::Zero();
    Quat ref_anchor_quat = Quat::Identity();
    bool have_anchor = false;
    float* out = e->frame.data();
    for (size_t k = 0; k < d_.terms.size(); ++k) {
      const PeerObservationTerm& t = d_.terms[k];
      const TermKind kind = kinds_[k];
      if ((kind == TermKind::kAnchorPos || kind == TermKind::kAnchorOri) && !have_anchor) {
        e->kinematics.AnchorPose(ref, &ref_anchor_pos, &ref_anchor_quat);
        have_anchor = true;
      }
      switch (kind) {
        case TermKind::kCommand:
          for (int j = 0; j < nj; ++j) out[j] = static_cast<float>(ref.joint_pos[j]);
          for (int j = 0; j < nj; ++j) out[nj + j] = static_cast<float>(ref.joint_vel[j]);
          break;
        case TermKind::kAnchorPos: {
          const Vec3 p = robot_anchor_quat.conjugate() * (ref_anchor_pos - robot_anchor_pos);
          for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(p[c]);
          break;
        }
        case TermKind::kAnchorOri: {
          // BeyondMimic: matrix_from_quat(q)[..., :2].reshape(-1), row by row.
          const Mat3 r = (robot_anchor_quat.conjugate() * ref_anchor_quat).toRotationMatrix();
          for (int row = 0; row < 3; ++row) {
            out[2 * row] = static_cast<float>(r(row, 0));
            out[2 * row + 1] = static_cast<float>(r(row, 1));
          }
          break;
        }
        case TermKind::kBaseLinVel: {
          // A free joint's qvel: world-frame linear, body-frame angular.
          const Vec3 v = root_quat.conjugate() * Vec3From(data->qvel + root_v);
          for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(v[c]);
          break;
        }
        case TermKind::kBaseAngVel:
          for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(data->qvel[root_v + 3 + c]);
          break;
        case TermKind::kProjectedGravity: {
          const Vec3 g = ProjectedGravity(root_quat);
          for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(g[c]);
          break;
        }
        case TermKind::kJointPos:
          for (int j = 0; j < nj; ++j) {
            out[j] = static_cast<float>(data->qpos[robot.joint_qpos_adr()[j]] - d_.default_joint_pos[j]);
          }
          break;
        case TermKind::kJointVel:
          for (int j = 0; j < nj; ++j) out[j] = static_cast<float>(data->qvel[robot.joint_dof_adr()[j]]);
          break;
        case TermKind::kLastAction:
          std::copy(e->last_action.begin(), e->last_action.end(), out);
          break;
      }
      for (int i = 0; i < t.frame_dim; ++i) out[i] *= t.scale[i];
      out += t.frame_dim;
    }
  }

  // Appends this frame to each term's history (a fresh episode fills it
  // with the first frame) and lays the observation out term by term.
  void PushHistory(PerEnv* e) const {
    const float* frame = e->frame.data();
    float* obs = e->obs.data();
    for (size_t k = 0; k < d_.terms.size(); ++k) {
      const int w = d_.terms[k].frame_dim, h = d_.terms[k].history;
      std::vector<float>& hist = e->history[k];
      if (!e->history_filled) {
        for (int s = 0; s < h; ++s) std::copy(frame, frame + w, hist.begin() + s * w);
      } else {
        std::copy(hist.begin() + w, hist.end(), hist.begin());
        std::copy(frame, frame + w, hist.end() - w);
      }
      obs = std::copy(hist.begin(), hist.end(), obs);
      frame += w;
    }
    e->history_filled = true;
  }

  DeployablePolicy policy_;
  PeerDeployment d_;
  std::shared_ptr<const RobotModel> robot_;
  int anchor_ = -1;
  std::vector<TermKind> kinds_;  // of d_.terms, resolved once
  std::vector<std::unique_ptr<PerEnv>> envs_;
};

}  // namespace

int PeerDeployment::observation_dim() const {
  int n = 0;
  for (const auto& t : terms) n += t.frame_dim * t.history;
  return n;
}

PeerDeployment LoadPeerDeployment(const std::string& deploy_yaml, const OnnxMlpPolicy& onnx,
                                  const std::string& onnx_path, const RobotModel& robot) {
  PeerDeployment d = deploy_yaml.empty() ? FromMetadata(onnx, onnx_path, robot) : FromYaml(deploy_yaml, robot);
  // The joints must be named somewhere: a deploy.yaml's joint_names of
  // ".*" and an identity joint_ids_map hold for any 29-joint robot.
  const auto names = onnx.metadata.find("joint_names");
  if (names != onnx.metadata.end() && !deploy_yaml.empty()) {
    CheckJointNames(SplitCsv(names->second), robot, onnx_path + ": metadata_props 'joint_names'");
    d.joints_named = true;
  }
  if (!d.joints_named) {
    ThrowError("{}: nothing names the policy's joints (actions.JointPositionAction.joint_names is '.*' or absent, "
               "and {} has no joint_names metadata), so nothing shows it was trained on {}'s joints in {}'s order; "
               "list them in actions.JointPositionAction.joint_names",
               d.source, onnx_path, robot.name(), robot.name());
  }
  if (d.terms.empty()) {
    ThrowError("{}: no observation terms ({})", d.source,
               deploy_yaml.empty() ? "metadata_props 'observation_names' is empty" : "field observations is empty");
  }
  if (d.observation_dim() != onnx.observation_dim()) {
    std::string widths;
    for (const auto& t : d.terms) widths += fmt::format("{}{} {}x{}", widths.empty() ? "" : ", ", t.name, t.frame_dim, t.history);
    ThrowError("{}: the observation terms give {} inputs ({}), the graph {} takes {}", d.source, d.observation_dim(),
               widths, onnx_path, onnx.observation_dim());
  }
  if (onnx.action_dim() != robot.num_joints()) {
    ThrowError("{}: the graph outputs {} actions; {} has {} joints", onnx_path, onnx.action_dim(), robot.name(),
               robot.num_joints());
  }
  if (mj_name2id(robot.model(), mjOBJ_BODY, d.anchor_body.c_str()) < 0) {
    ThrowError("{}: anchor body '{}' is not a body of {}'s model {}", d.source, d.anchor_body, robot.name(),
               robot.mjcf_path());
  }
  if (!(d.control_dt > 0)) ThrowError("{}: field step_dt: {}: expected a positive time step", d.source, d.control_dt);
  for (size_t j = 0; j < d.stiffness.size(); ++j) {
    if (!(d.stiffness[j] >= 0) || !(d.damping[j] >= 0)) {
      ThrowError("{}: joint {} ({}): stiffness {} and damping {} must be non-negative", d.source, j,
                 robot.joint_names()[j], d.stiffness[j], d.damping[j]);
    }
  }
  return d;
}

std::shared_ptr<const RobotModel> PeerRobot(const RobotModel& robot, const PeerDeployment& d) {
  config::RobotSpec spec = robot.spec();
  for (int j = 0; j < spec.joints_size(); ++j) {
    auto* js = spec.mutable_joints(j);
    js->set_kp(d.stiffness[j]);
    js->set_kd(d.damping[j]);
    js->set_action_scale(d.action_scale[j]);
    js->set_default_pos(d.action_offset[j]);
  }
  // An unclipped peer action: a bound no policy output reaches.
  spec.set_action_clip(std::isfinite(d.action_clip) ? d.action_clip : 1e6);
  return RobotModel::FromSpec(spec, robot.spec_path());
}

PeerEval LoadPeerEval(const std::string& onnx_path, const std::string& deploy_yaml, const RobotModel& robot,
                      const config::EnvConfig& env_config) {
  const OnnxMlpPolicy onnx = ReadOnnxPolicy(onnx_path);
  if (onnx.has_heft_manifest) {
    ThrowError("{}: a heft export (it has a heft_manifest); run it without --deploy", onnx_path);
  }
  if (onnx.latent_dim() > 0) ThrowError("{}: a graph with an adapter is heft's layout, not a peer's", onnx_path);
  PeerDeployment d = LoadPeerDeployment(deploy_yaml, onnx, onnx_path, robot);
  const double substeps = d.control_dt / env_config.physics_dt();
  if (std::abs(substeps - std::round(substeps)) > 1e-6 || std::round(substeps) < 1) {
    ThrowError("{}: step_dt {} s: not a whole number of heft's physics steps ({} s)", d.source, d.control_dt,
               env_config.physics_dt());
  }
  PeerEval out;
  out.robot = PeerRobot(robot, d);
  const int anchor = mj_name2id(out.robot->model(), mjOBJ_BODY, d.anchor_body.c_str());
  auto policy = std::make_unique<PeerEvalPolicy>(DeployablePolicy::FromOnnx(onnx, onnx_path, SelectGemvKernel()), d,
                                                 out.robot, anchor);
  config::CheckpointManifest m;
  m.set_robot(robot.name());
  config::EnvConfig* env = m.mutable_config()->mutable_env_config();
  *env = env_config;
  env->mutable_action()->set_offset(config::ActionConfig::DEFAULT_POSE);
  env->mutable_action()->set_scale_multiplier(1.0);
  env->set_control_dt(d.control_dt);
  policy->SetManifest(m);
  out.policy = std::move(policy);
  return out;
}

}  // namespace heft

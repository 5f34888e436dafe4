#include "heft/sim/peer_observation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <sstream>

#include <fmt/format.h>
#include <mujoco/mujoco.h>
#include <yaml-cpp/yaml.h>

#include "heft/common/error.h"
#include "heft/common/math.h"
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

// Term `name`'s kind and width; an unknown one is an error at `where`.
const TermInfo& TermInfoOf(const std::string& name, const std::string& where) {
  const auto it = KnownTerms().find(name);
  if (it == KnownTerms().end()) {
    ThrowError("{}: observation term '{}' is not supported (heft builds {})", where, name, KnownTermNames());
  }
  return it->second;
}

// The anchor body's id in `robot`'s model; one it lacks is an error.
int AnchorBodyId(const RobotModel& robot, const PeerDeployment& d) {
  const int id = mj_name2id(robot.model(), mjOBJ_BODY, d.anchor_body.c_str());
  if (id < 0) {
    ThrowError("{}: anchor body '{}' is not a body of {}'s model {}", d.source, d.anchor_body, robot.name(),
               robot.mjcf_path());
  }
  return id;
}

PeerObservationTerm MakeTerm(const std::string& name, int joints, const std::string& where) {
  const TermInfo& info = TermInfoOf(name, where);
  PeerObservationTerm t;
  t.name = name;
  t.frame_dim = info.dim_per_joint * joints + info.fixed;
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

PeerDeployment FromMetadata(const PeerGraph& graph, const RobotModel& robot) {
  const std::string& onnx_path = graph.path;
  const auto& metadata = graph.metadata;
  const int nj = robot.num_joints();
  PeerDeployment d;
  d.source = onnx_path + " metadata_props";
  auto get = [&](const char* key) -> const std::string& {
    const auto it = metadata.find(key);
    if (it == metadata.end()) {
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
  if (metadata.count("anchor_body_name")) d.anchor_body = metadata.at("anchor_body_name");
  for (const std::string& name : SplitCsv(get("observation_names"))) {
    d.terms.push_back(MakeTerm(name, nj, onnx_path + ": metadata_props 'observation_names'"));
  }
  return d;
}

}  // namespace

int PeerDeployment::observation_dim() const {
  int n = 0;
  for (const auto& t : terms) n += t.frame_dim * t.history;
  return n;
}

double PeerDeployment::JointTarget(int j, double a) const {
  return action_offset[j] + action_scale[j] * std::clamp(a, -action_clip, action_clip);
}

PeerDeployment LoadPeerDeployment(const std::string& deploy_yaml, const PeerGraph& graph, const RobotModel& robot) {
  const std::string& onnx_path = graph.path;
  PeerDeployment d = deploy_yaml.empty() ? FromMetadata(graph, robot) : FromYaml(deploy_yaml, robot);
  // The joints must be named somewhere: a deploy.yaml's joint_names of
  // ".*" and an identity joint_ids_map hold for any 29-joint robot.
  const auto names = graph.metadata.find("joint_names");
  if (names != graph.metadata.end() && !deploy_yaml.empty()) {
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
  if (d.observation_dim() != graph.observation_dim) {
    std::string widths;
    for (const auto& t : d.terms) widths += fmt::format("{}{} {}x{}", widths.empty() ? "" : ", ", t.name, t.frame_dim, t.history);
    ThrowError("{}: the observation terms give {} inputs ({}), the graph {} takes {}", d.source, d.observation_dim(),
               widths, onnx_path, graph.observation_dim);
  }
  if (graph.action_dim != robot.num_joints()) {
    ThrowError("{}: the graph outputs {} actions; {} has {} joints", onnx_path, graph.action_dim, robot.name(),
               robot.num_joints());
  }
  AnchorBodyId(robot, d);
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

// The anchor body's world pose for a root pose and joints: forward
// kinematics on a scratch copy of the robot's model.
class PeerObservation::Kinematics {
 public:
  Kinematics(const RobotModel& robot, int anchor_body)
      : robot_(robot), anchor_(anchor_body), data_(mj_makeData(robot.model())) {}
  ~Kinematics() { mj_deleteData(data_); }
  Kinematics(const Kinematics&) = delete;
  Kinematics& operator=(const Kinematics&) = delete;

  void AnchorPose(const double* root_pos, const double* root_quat, const double* joint_pos, Vec3* pos, Quat* quat) {
    static constexpr double kOrigin[3] = {0, 0, 0};
    WriteRobotQpos(robot_, root_pos ? root_pos : kOrigin, root_quat, joint_pos, data_);
    mj_kinematics(robot_.model(), data_);
    *pos = Vec3From(data_->xpos + 3 * anchor_);
    *quat = QuatFromWxyz(data_->xquat + 4 * anchor_);
  }

 private:
  const RobotModel& robot_;
  int anchor_;
  mjData* data_;
};

PeerObservation::PeerObservation(std::shared_ptr<const RobotModel> robot, PeerDeployment deployment)
    : robot_(std::move(robot)), d_(std::move(deployment)) {
  kinematics_ = std::make_unique<Kinematics>(*robot_, AnchorBodyId(*robot_, d_));
  int width = 0;
  for (const auto& t : d_.terms) {
    kinds_.push_back(static_cast<int>(TermInfoOf(t.name, d_.source).kind));
    width += t.frame_dim;
    history_.emplace_back(static_cast<size_t>(t.history) * t.frame_dim, 0.0f);
  }
  frame_.assign(width, 0.0f);
  obs_.assign(d_.observation_dim(), 0.0f);
  last_action_.assign(robot_->num_joints(), 0.0f);
}

PeerObservation::~PeerObservation() = default;

std::string PeerObservation::TermsNeedingBaseEstimate() const {
  std::string out;
  for (size_t k = 0; k < d_.terms.size(); ++k) {
    const auto kind = static_cast<TermKind>(kinds_[k]);
    if (kind == TermKind::kAnchorPos || kind == TermKind::kBaseLinVel) out += (out.empty() ? "" : ", ") + d_.terms[k].name;
  }
  return out;
}

void PeerObservation::Reset() {
  std::fill(last_action_.begin(), last_action_.end(), 0.0f);
  history_filled_ = false;
}

void PeerObservation::SetLastAction(const float* action) {
  std::copy(action, action + last_action_.size(), last_action_.begin());
}

const float* PeerObservation::Build(const PeerState& state, const FrameView& reference) {
  CurrentFrame(state, reference);
  PushHistory();
  return obs_.data();
}

// This control step's value of every term (unscaled, then scaled).
void PeerObservation::CurrentFrame(const PeerState& state, const FrameView& ref) {
  const int nj = robot_->num_joints();
  const Quat root_quat = QuatFromWxyz(state.root_quat);
  Vec3 robot_anchor_pos = Vec3::Zero(), ref_anchor_pos = Vec3::Zero();
  Quat robot_anchor_quat = Quat::Identity(), ref_anchor_quat = Quat::Identity();
  bool have_anchor = false;
  float* out = frame_.data();
  for (size_t k = 0; k < d_.terms.size(); ++k) {
    const PeerObservationTerm& t = d_.terms[k];
    const auto kind = static_cast<TermKind>(kinds_[k]);
    if ((kind == TermKind::kAnchorPos || kind == TermKind::kAnchorOri) && !have_anchor) {
      kinematics_->AnchorPose(state.root_pos, state.root_quat, state.joint_pos, &robot_anchor_pos, &robot_anchor_quat);
      kinematics_->AnchorPose(ref.root_pos, ref.root_quat, ref.joint_pos, &ref_anchor_pos, &ref_anchor_quat);
      have_anchor = true;
    }
    auto need = [&](const double* p, const char* what) {
      if (p == nullptr) ThrowError("{}: observation term '{}' needs the {}, which this robot state lacks", d_.source, t.name, what);
    };
    switch (kind) {
      case TermKind::kCommand:
        need(ref.joint_vel, "reference joint velocities");
        for (int j = 0; j < nj; ++j) out[j] = static_cast<float>(ref.joint_pos[j]);
        for (int j = 0; j < nj; ++j) out[nj + j] = static_cast<float>(ref.joint_vel[j]);
        break;
      case TermKind::kAnchorPos: {
        need(state.root_pos, "base's world position");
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
        need(state.root_lin_vel, "base's linear velocity");
        const Vec3 v = root_quat.conjugate() * Vec3From(state.root_lin_vel);
        for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(v[c]);
        break;
      }
      case TermKind::kBaseAngVel:
        for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(state.root_ang_vel[c]);
        break;
      case TermKind::kProjectedGravity: {
        const Vec3 g = ProjectedGravity(root_quat);
        for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(g[c]);
        break;
      }
      case TermKind::kJointPos:
        for (int j = 0; j < nj; ++j) out[j] = static_cast<float>(state.joint_pos[j] - d_.default_joint_pos[j]);
        break;
      case TermKind::kJointVel:
        for (int j = 0; j < nj; ++j) out[j] = static_cast<float>(state.joint_vel[j]);
        break;
      case TermKind::kLastAction:
        std::copy(last_action_.begin(), last_action_.end(), out);
        break;
    }
    for (int i = 0; i < t.frame_dim; ++i) out[i] *= t.scale[i];
    out += t.frame_dim;
  }
}

// Appends this frame to each term's history (a fresh episode fills it
// with the first frame) and lays the observation out term by term.
void PeerObservation::PushHistory() {
  const float* frame = frame_.data();
  float* obs = obs_.data();
  for (size_t k = 0; k < d_.terms.size(); ++k) {
    const int w = d_.terms[k].frame_dim, h = d_.terms[k].history;
    std::vector<float>& hist = history_[k];
    if (!history_filled_) {
      for (int s = 0; s < h; ++s) std::copy(frame, frame + w, hist.begin() + static_cast<size_t>(s) * w);
    } else {
      std::copy(hist.begin() + w, hist.end(), hist.begin());
      std::copy(frame, frame + w, hist.end() - w);
    }
    obs = std::copy(hist.begin(), hist.end(), obs);
    frame += w;
  }
  history_filled_ = true;
}

}  // namespace heft

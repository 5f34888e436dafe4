#include "heft/view/scene.h"

#include <cmath>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/robot/robot_state.h"

namespace heft {
namespace {

const char* GeomTypeName(int type) {
  switch (type) {
    case mjGEOM_PLANE: return "plane";
    case mjGEOM_HFIELD: return "hfield";
    case mjGEOM_SPHERE: return "sphere";
    case mjGEOM_CAPSULE: return "capsule";
    case mjGEOM_ELLIPSOID: return "ellipsoid";
    case mjGEOM_CYLINDER: return "cylinder";
    case mjGEOM_BOX: return "box";
    case mjGEOM_MESH: return "mesh";
    default: return "other";
  }
}

bool AllFinite(const std::vector<double>& v) {
  for (double x : v) {
    if (!std::isfinite(x)) return false;
  }
  return true;
}

// Appends "[a,b,...]" with `digits` decimals, trailing zeros dropped.
void AppendArray(std::string* out, const double* v, size_t n, int digits) {
  out->push_back('[');
  for (size_t i = 0; i < n; ++i) {
    if (i > 0) out->push_back(',');
    std::string s = fmt::format("{:.{}f}", v[i], digits);
    // Trim "0.50000" to "0.5" and "-0.00000" to "0".
    while (s.size() > 1 && s.back() == '0') s.pop_back();
    if (s.back() == '.') s.pop_back();
    if (s == "-0") s = "0";
    out->append(s);
  }
  out->push_back(']');
}

std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out.push_back('\\');
      out.push_back(c);
    } else if (static_cast<unsigned char>(c) < 0x20) {
      out += fmt::format("\\u{:04x}", static_cast<int>(c));
    } else {
      out.push_back(c);
    }
  }
  return out + "\"";
}

}  // namespace

ViewerRobot ExportViewerRobot(const RobotModel& robot) {
  const mjModel* m = robot.model();
  ViewerRobot out;
  out.name = robot.name();
  for (int b = 0; b < m->nbody; ++b) {
    const char* name = mj_id2name(m, mjOBJ_BODY, b);
    out.body_names.push_back(name ? name : fmt::format("body_{}", b));
  }
  for (int g = 0; g < m->ngeom; ++g) {
    ViewerGeom v;
    v.type = GeomTypeName(m->geom_type[g]);
    v.body = m->geom_bodyid[g];
    v.group = m->geom_group[g];
    for (int k = 0; k < 3; ++k) v.size[k] = m->geom_size[3 * g + k];
    for (int k = 0; k < 3; ++k) v.pos[k] = m->geom_pos[3 * g + k];
    for (int k = 0; k < 4; ++k) v.quat[k] = m->geom_quat[4 * g + k];
    for (int k = 0; k < 4; ++k) v.rgba[k] = m->geom_rgba[4 * g + k];
    out.geoms.push_back(v);
  }
  out.payload_bodies = robot.payload_body_ids();
  return out;
}

ViewerTrack TrackFromQpos(const RobotModel& robot, const std::string& label, const std::vector<double>& root_pos,
                          const std::vector<double>& root_quat, const std::vector<double>& joint_pos) {
  const int nj = robot.num_joints();
  const size_t frames = root_pos.size() / 3;
  if (root_pos.size() % 3 != 0 || root_quat.size() != 4 * frames || joint_pos.size() != frames * nj) {
    ThrowError("{}: root_pos {} values, root_quat {}, joint_pos {}: expected {} frames of 3, 4 and {} (the robot's "
               "joints)",
               label, root_pos.size(), root_quat.size(), joint_pos.size(), frames, nj);
  }
  if (!AllFinite(root_pos) || !AllFinite(root_quat) || !AllFinite(joint_pos)) {
    ThrowError("{}: a root pose or joint position is not finite", label);
  }
  const mjModel* m = robot.model();
  mjData* d = mj_makeData(m);
  ViewerTrack t;
  t.label = label;
  t.frames = static_cast<int>(frames);
  t.body_pos.reserve(frames * m->nbody * 3);
  t.body_quat.reserve(frames * m->nbody * 4);
  for (size_t f = 0; f < frames; ++f) {
    // FK through the same qpos writer the simulator uses.
    WriteRobotQpos(robot, &root_pos[3 * f], &root_quat[4 * f], &joint_pos[f * nj], d);
    ComputeKinematics(m, d);
    t.body_pos.insert(t.body_pos.end(), d->xpos, d->xpos + 3 * m->nbody);
    t.body_quat.insert(t.body_quat.end(), d->xquat, d->xquat + 4 * m->nbody);
  }
  mj_deleteData(d);
  return t;
}

ViewerTrack TrackFromClip(const RobotModel& robot, const Clip& clip, int first, int count) {
  if (clip.joint_names != robot.joint_names()) {
    ThrowError("clip '{}': its {} joints are not robot {}'s {} joints in actuator order", clip.name,
               clip.num_joints(), robot.name(), robot.num_joints());
  }
  if (count < 0) count = clip.num_frames - first;
  if (first < 0 || count < 1 || first + count > clip.num_frames) {
    ThrowError("clip '{}': frames [{}, {}): expected a non-empty range inside its {} frames", clip.name, first,
               first + count, clip.num_frames);
  }
  const int nj = clip.num_joints();
  auto slice = [&](const std::vector<double>& v, int per) {
    return std::vector<double>(v.begin() + static_cast<ptrdiff_t>(first) * per,
                               v.begin() + static_cast<ptrdiff_t>(first + count) * per);
  };
  ViewerTrack t = TrackFromQpos(robot, "clip '" + clip.name + "'", slice(clip.root_pos, 3), slice(clip.root_quat, 4),
                                slice(clip.joint_pos, nj));
  t.label = "reference: " + clip.name;
  t.first_clip_frame = first;
  return t;
}

std::string SceneJson(const ViewerScene& s) {
  std::string o;
  o.reserve(1 << 20);
  const ViewerRobot& r = s.robot;
  o += "{\"robot\":{\"name\":" + JsonString(r.name) + ",\"bodies\":[";
  for (size_t b = 0; b < r.body_names.size(); ++b) o += (b ? "," : "") + JsonString(r.body_names[b]);
  o += "],\"payload_bodies\":[";
  for (size_t i = 0; i < r.payload_bodies.size(); ++i) o += fmt::format("{}{}", i ? "," : "", r.payload_bodies[i]);
  o += "],\"geoms\":[";
  for (size_t g = 0; g < r.geoms.size(); ++g) {
    const ViewerGeom& v = r.geoms[g];
    const double rgba[4] = {v.rgba[0], v.rgba[1], v.rgba[2], v.rgba[3]};
    o += fmt::format("{}{{\"type\":{},\"body\":{},\"group\":{},\"size\":", g ? "," : "", JsonString(v.type), v.body,
                     v.group);
    AppendArray(&o, v.size, 3, 5);
    o += ",\"pos\":";
    AppendArray(&o, v.pos, 3, 5);
    o += ",\"quat\":";
    AppendArray(&o, v.quat, 4, 5);
    o += ",\"rgba\":";
    AppendArray(&o, rgba, 4, 3);
    o += "}";
  }
  o += fmt::format("]}},\"fps\":{},\"motion\":{},\"tracks\":[", s.fps, JsonString(s.motion));
  for (size_t i = 0; i < s.tracks.size(); ++i) {
    const ViewerTrack& t = s.tracks[i];
    o += fmt::format("{}{{\"label\":{},\"frames\":{},\"first_clip_frame\":{},\"load_kg\":{},\"completed\":{},"
                     "\"body_pos\":",
                     i ? "," : "", JsonString(t.label), t.frames, t.first_clip_frame, t.load_kg,
                     t.completed ? "true" : "false");
    AppendArray(&o, t.body_pos.data(), t.body_pos.size(), 4);
    o += ",\"body_quat\":";
    AppendArray(&o, t.body_quat.data(), t.body_quat.size(), 5);
    o += ",\"wrist_force\":";
    if (t.wrist_force.empty()) {
      o += "null";
    } else {
      AppendArray(&o, t.wrist_force.data(), t.wrist_force.size(), 3);
    }
    o += "}";
  }
  o += "],\"caps\":";
  if (s.caps.present) {
    o += fmt::format("{{\"source\":{},\"window_s\":{},\"global_cap_kg\":{},\"cap_kg\":", JsonString(s.caps.source),
                     s.caps.window_s, s.caps.global_cap_kg);
    AppendArray(&o, s.caps.cap_kg.data(), s.caps.cap_kg.size(), 3);
    o += "}";
  } else {
    o += "null";
  }
  o += "}";
  return o;
}

}  // namespace heft

#include "heft/robot/mjcf_import.h"

#include <libxml/parser.h>
#include <libxml/tree.h>
#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <regex>
#include <sstream>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/common/text_proto.h"
#include "heft/robot.pb.h"
#include "heft/robot/robot_model.h"

namespace heft {
namespace {

namespace fs = std::filesystem;

std::string Prop(xmlNode* node, const char* name) {
  xmlChar* v = xmlGetProp(node, reinterpret_cast<const xmlChar*>(name));
  if (v == nullptr) return "";
  std::string s(reinterpret_cast<const char*>(v));
  xmlFree(v);
  return s;
}
bool HasProp(xmlNode* node, const char* name) {
  return xmlHasProp(node, reinterpret_cast<const xmlChar*>(name)) != nullptr;
}
void SetProp(xmlNode* node, const char* name, const std::string& value) {
  xmlSetProp(node, reinterpret_cast<const xmlChar*>(name), reinterpret_cast<const xmlChar*>(value.c_str()));
}
void UnsetProp(xmlNode* node, const char* name) { xmlUnsetProp(node, reinterpret_cast<const xmlChar*>(name)); }
std::string Name(xmlNode* node) { return reinterpret_cast<const char*>(node->name); }
bool Is(xmlNode* node, const char* name) { return node->type == XML_ELEMENT_NODE && Name(node) == name; }

// Every element below `root`, depth first, parents before children.
void Walk(xmlNode* root, const std::function<void(xmlNode*)>& f) {
  for (xmlNode* n = root; n != nullptr; n = n->next) {
    if (n->type != XML_ELEMENT_NODE) continue;
    xmlNode* next_child = n->children;
    f(n);
    Walk(next_child, f);
  }
}

// "lo hi" as two numbers, or throws naming the file, element and value.
std::pair<double, double> Range(const std::string& text, const std::string& where) {
  std::istringstream in(text);
  double lo, hi;
  if (!(in >> lo >> hi) || !(lo <= hi)) ThrowError("{}: value '{}': expected 'lo hi' with lo <= hi", where, text);
  return {lo, hi};
}

// The enclosing <default class="..."> of a node inside <default> ("main"
// for the top one, as MuJoCo names it); "" outside <default>.
std::string DefaultClassOf(xmlNode* node) {
  for (xmlNode* p = node->parent; p != nullptr && p->type == XML_ELEMENT_NODE; p = p->parent) {
    if (Is(p, "default")) {
      const std::string c = Prop(p, "class");
      return c.empty() ? "main" : c;
    }
  }
  return "";
}

// The default class an element outside <default> takes: its own `class`,
// else the nearest enclosing body's `childclass`, else "main".
std::string EffectiveClass(xmlNode* node) {
  const std::string own = Prop(node, "class");
  if (!own.empty()) return own;
  for (xmlNode* p = node->parent; p != nullptr && p->type == XML_ELEMENT_NODE; p = p->parent) {
    if ((Is(p, "body") || Is(p, "frame") || Is(p, "worldbody")) && !Prop(p, "childclass").empty()) {
      return Prop(p, "childclass");
    }
  }
  return "main";
}

// Each default class's parent class (nested <default>s inherit).
std::map<std::string, std::string> DefaultParents(xmlNode* root) {
  std::map<std::string, std::string> parent;
  std::function<void(xmlNode*, const std::string&)> visit = [&](xmlNode* n, const std::string& up) {
    for (xmlNode* c = n->children; c != nullptr; c = c->next) {
      if (!Is(c, "default")) continue;
      const std::string name = Prop(c, "class").empty() ? "main" : Prop(c, "class");
      parent[name] = up;
      visit(c, name);
    }
  };
  visit(root, "");
  return parent;
}

// Whether `node` lies inside any node of `set`.
bool InsideAny(xmlNode* node, const std::vector<xmlNode*>& set) {
  for (xmlNode* p = node->parent; p != nullptr; p = p->parent) {
    if (std::find(set.begin(), set.end(), p) != set.end()) return true;
  }
  return false;
}

}  // namespace

std::string MjcfImportReport::Describe() const {
  std::string s = fmt::format("heft robot import: {} joints, {:.3f} kg\n  MJCF (MuJoCo 2.2.2): {}\n  RobotSpec: {}\n",
                              num_joints, total_mass_kg, mjcf_out, spec_out);
  s += "translated:\n";
  for (const auto& t : translated) s += "  " + t + "\n";
  if (translated.empty()) s += "  (nothing)\n";
  s += "dropped:\n";
  for (const auto& d : dropped) s += "  " + d + "\n";
  if (dropped.empty()) s += "  (nothing)\n";
  s += "to fill in, in the RobotSpec (then delete each from its todo list):\n";
  for (const auto& t : todo) s += "  " + t + "\n";
  return s;
}

MjcfImportReport ImportMjcf(const std::string& mjcf_path, const std::string& out_dir, const std::string& name_in) {
  if (!fs::is_regular_file(mjcf_path)) ThrowError("{}: no such MJCF file", mjcf_path);
  const fs::path source = fs::absolute(mjcf_path);
  const std::string name = name_in.empty() ? source.stem().string() : name_in;
  if (name.empty() || name.find_first_of("/\\ ") != std::string::npos) {
    ThrowError("{}: robot name '{}' (--name, or the file's stem): expected a plain name", mjcf_path, name);
  }
  const fs::path out = fs::absolute(out_dir);
  if (fs::absolute(out / (name + ".xml")).lexically_normal() == source.lexically_normal()) {
    ThrowError("{}: --out {} would overwrite the source file: choose another directory or --name", mjcf_path,
               out_dir);
  }
  MjcfImportReport report;
  report.mjcf_out = (out / (name + ".xml")).string();
  report.spec_out = (out / (name + ".textproto")).string();
  report.report_out = (out / "import_report.txt").string();

  xmlDoc* doc = xmlReadFile(source.c_str(), nullptr, XML_PARSE_NONET | XML_PARSE_NOERROR | XML_PARSE_NOWARNING);
  if (doc == nullptr) {
    const xmlError* e = xmlGetLastError();
    ThrowError("{}: not XML: {}", mjcf_path, e != nullptr && e->message != nullptr ? e->message : "parse failed");
  }
  struct DocGuard {
    xmlDoc* d;
    ~DocGuard() { xmlFreeDoc(d); }
  } guard{doc};
  xmlNode* root = xmlDocGetRootElement(doc);
  if (root == nullptr || Name(root) != "mujoco") ThrowError("{}: the root element is not <mujoco>", mjcf_path);
  Walk(root, [&](xmlNode* n) {
    if (Is(n, "include")) {
      ThrowError("{}: <include file=\"{}\">: includes are not followed; merge the file first", mjcf_path,
                 Prop(n, "file"));
    }
  });
  fs::create_directories(out);

  // 1. actuatorfrcrange: per joint (explicit, or by the joint's class).
  std::map<std::string, std::pair<double, double>> class_range, joint_range;
  std::vector<xmlNode*> removed;
  Walk(root, [&](xmlNode* n) {
    if (Is(n, "joint") && HasProp(n, "actuatorfrcrange")) {
      const std::string cls = DefaultClassOf(n);
      const auto r = Range(Prop(n, "actuatorfrcrange"),
                           fmt::format("{}: <joint{}> actuatorfrcrange", mjcf_path,
                                       cls.empty() ? " name=\"" + Prop(n, "name") + "\"" : " in default class " + cls));
      if (!cls.empty()) {
        class_range[cls] = r;
      } else if (!Prop(n, "name").empty()) {
        joint_range[Prop(n, "name")] = r;
      }
    }
  });
  const std::map<std::string, std::string> class_parent = DefaultParents(root);
  // A class's range, or the nearest ancestor class's.
  auto range_of_class = [&](std::string cls) -> const std::pair<double, double>* {
    for (int depth = 0; !cls.empty() && depth < 64; ++depth) {
      const auto it = class_range.find(cls);
      if (it != class_range.end()) return &it->second;
      const auto up = class_parent.find(cls);
      cls = up == class_parent.end() ? "" : up->second;
    }
    return nullptr;
  };
  Walk(root, [&](xmlNode* n) {
    if (Is(n, "joint") && DefaultClassOf(n).empty() && !Prop(n, "name").empty() &&
        !joint_range.count(Prop(n, "name"))) {
      if (const auto* r = range_of_class(EffectiveClass(n))) joint_range[Prop(n, "name")] = *r;
    }
  });
  // Actuator classes whose defaults give a ctrlrange already.
  std::map<std::string, bool> class_ctrlrange;
  Walk(root, [&](xmlNode* n) {
    if (n->parent != nullptr && Is(n->parent, "default") && HasProp(n, "ctrlrange")) {
      class_ctrlrange[DefaultClassOf(n)] = true;
    }
  });
  auto class_has_ctrlrange = [&](std::string cls) {
    for (int depth = 0; !cls.empty() && depth < 64; ++depth) {
      if (class_ctrlrange.count(cls)) return true;
      const auto up = class_parent.find(cls);
      cls = up == class_parent.end() ? "" : up->second;
    }
    return false;
  };
  int ctrlranges = 0;
  Walk(root, [&](xmlNode* n) {
    if (n->parent == nullptr || !Is(n->parent, "actuator")) return;
    const std::string joint = Prop(n, "joint");
    const auto it = joint_range.find(joint);
    if (joint.empty() || it == joint_range.end() || HasProp(n, "ctrlrange") ||
        class_has_ctrlrange(EffectiveClass(n))) {
      return;
    }
    SetProp(n, "ctrlrange", fmt::format("{} {}", it->second.first, it->second.second));
    SetProp(n, "ctrllimited", "true");
    ++ctrlranges;
  });
  if (!joint_range.empty()) {
    report.translated.push_back(fmt::format(
        "joint actuatorfrcrange (3.x) on {} joints: the torque limits in the RobotSpec, and ctrlrange on {} "
        "actuators that had none",
        joint_range.size(), ctrlranges));
  }
  int frc_attrs = 0, frc_sensors = 0;
  Walk(root, [&](xmlNode* n) {
    for (const char* a : {"actuatorfrcrange", "actuatorfrclimited"}) {
      if (Is(n, "joint") && HasProp(n, a)) {
        UnsetProp(n, a);
        ++frc_attrs;
      }
    }
    if (Is(n, "jointactuatorfrc")) {
      removed.push_back(n);
      ++frc_sensors;
    }
  });
  if (frc_sensors > 0) report.dropped.push_back(fmt::format("{} jointactuatorfrc sensors (3.x)", frc_sensors));
  for (xmlNode* n : removed) {
    xmlUnlinkNode(n);
    xmlFreeNode(n);
  }
  removed.clear();

  // 2. Compiler: autolimits (3.x's default) and asset directories.
  xmlNode* compiler = nullptr;
  for (xmlNode* n = root->children; n != nullptr; n = n->next) {
    if (Is(n, "compiler")) compiler = n;
  }
  if (compiler == nullptr) {
    compiler = xmlNewNode(nullptr, reinterpret_cast<const xmlChar*>("compiler"));
    if (root->children != nullptr) {
      xmlAddPrevSibling(root->children, compiler);
    } else {
      xmlAddChild(root, compiler);
    }
  }
  if (!HasProp(compiler, "autolimits")) {
    SetProp(compiler, "autolimits", "true");
    report.translated.push_back("compiler autolimits=\"true\" written (3.x's default; 2.2.2's is false)");
  }
  const fs::path source_dir = source.parent_path();
  // assetdir (3.x) sets both directories; 2.2.2 knows only meshdir and
  // texturedir, which the output sets relative to itself.
  const std::string assetdir = Prop(compiler, "assetdir");
  if (HasProp(compiler, "assetdir")) {
    UnsetProp(compiler, "assetdir");
    report.translated.push_back(fmt::format("compiler assetdir '{}' (3.x) -> meshdir and texturedir", assetdir));
  }
  for (const char* a : {"meshdir", "texturedir"}) {
    const std::string dir = HasProp(compiler, a) ? Prop(compiler, a) : assetdir;
    const fs::path abs = dir.empty() ? source_dir : (fs::path(dir).is_absolute() ? fs::path(dir) : source_dir / dir);
    const std::string rel = fs::relative(abs, out).string();
    SetProp(compiler, a, rel.empty() ? "." : rel);
    report.translated.push_back(fmt::format("compiler {}: '{}' -> '{}' (relative to the output)", a, dir, rel));
  }
  // 3. Option: integrator.
  Walk(root, [&](xmlNode* n) {
    if (Is(n, "option") && (Prop(n, "integrator") == "implicitfast" || Prop(n, "integrator") == "implicit")) {
      report.translated.push_back(fmt::format("option integrator '{}' -> 'Euler' (heft's stepping pipeline runs "
                                              "Euler)",
                                              Prop(n, "integrator")));
      SetProp(n, "integrator", "Euler");
    }
  });
  // 4. A floor.
  bool floor = false;
  xmlNode* worldbody = nullptr;
  Walk(root, [&](xmlNode* n) {
    if (Is(n, "worldbody") && worldbody == nullptr) worldbody = n;
    if (Is(n, "geom") && Prop(n, "name") == "floor") floor = true;
  });
  if (worldbody == nullptr) ThrowError("{}: no <worldbody>", mjcf_path);
  if (!floor) {
    xmlNode* g = xmlNewNode(nullptr, reinterpret_cast<const xmlChar*>("geom"));
    SetProp(g, "name", "floor");
    SetProp(g, "type", "plane");
    SetProp(g, "size", "0 0 0.05");
    if (worldbody->children != nullptr) {
      xmlAddPrevSibling(worldbody->children, g);
    } else {
      xmlAddChild(worldbody, g);
    }
    report.translated.push_back("a plane geom 'floor' added to the worldbody (heft needs one)");
  }

  // 5. Compile with 2.2.2; drop what it does not recognize, and retry.
  mjModel* model = nullptr;
  const std::regex unrecognized_attr(R"(unrecognized attribute: '([^']+)')");
  const std::regex unrecognized_elem(R"(unrecognized (?:element|object|model element))");
  const std::regex element_name(R"(Element '([^']+)')");
  for (int attempt = 0; attempt < 50 && model == nullptr; ++attempt) {
    if (xmlSaveFormatFileEnc(report.mjcf_out.c_str(), doc, "UTF-8", 1) < 0) {
      ThrowError("{}: cannot write the translated MJCF", report.mjcf_out);
    }
    char error[2048] = "";
    model = mj_loadXML(report.mjcf_out.c_str(), nullptr, error, sizeof(error));
    if (model != nullptr) break;
    const std::string msg(error);
    std::smatch attr, elem;
    const bool has_elem = std::regex_search(msg, elem, element_name);
    if (std::regex_search(msg, attr, unrecognized_attr) && has_elem) {
      const std::string a = attr[1], e = elem[1];
      // On what shapes the dynamics or the control (joints, actuators,
      // bodies, geoms) dropping is not safe: refuse, naming it.
      static const char* kNeeded[] = {"joint", "freejoint", "body", "geom", "motor", "position", "velocity",
                                      "general", "inertial", "default"};
      for (const char* k : kNeeded) {
        if (e == k) {
          ThrowError("{}: <{} {}=...>: MuJoCo 2.2.2 does not know this attribute, and heft cannot drop it from a "
                     "<{}> without changing the robot (translate it by hand)",
                     mjcf_path, e, a, e);
        }
      }
      int count = 0;
      Walk(root, [&](xmlNode* n) {
        if (Is(n, e.c_str()) && HasProp(n, a.c_str())) {
          UnsetProp(n, a.c_str());
          ++count;
        }
      });
      if (count == 0) ThrowError("{}: MuJoCo 2.2.2: {}", mjcf_path, msg);
      report.dropped.push_back(fmt::format("attribute {}=\"...\" on {} <{}> (MuJoCo 2.2.2 does not know it)", a, count, e));
      continue;
    }
    if (std::regex_search(msg, unrecognized_elem) && has_elem) {
      const std::string e = elem[1];
      Walk(root, [&](xmlNode* n) {
        if (Is(n, e.c_str()) && !InsideAny(n, removed)) removed.push_back(n);
      });
      for (xmlNode* n : removed) {
        if (n->parent != nullptr && Is(n->parent, "actuator")) {
          ThrowError("{}: <actuator><{}>: MuJoCo 2.2.2 has no such actuator, and dropping it would drop a motor "
                     "(rewrite it as <motor>, <position> or <general>)",
                     mjcf_path, e);
        }
        bool holds_elements = false;
        for (xmlNode* c = n->children; c != nullptr; c = c->next) holds_elements |= c->type == XML_ELEMENT_NODE;
        bool in_world = false;
        for (xmlNode* p = n->parent; p != nullptr && p->type == XML_ELEMENT_NODE; p = p->parent) in_world |= Is(p, "worldbody");
        if (in_world && holds_elements) {
          ThrowError("{}: <{}> in the worldbody holds other elements (bodies, geoms, ...): MuJoCo 2.2.2 does not "
                     "know it, and dropping it would drop them (rewrite it by hand)",
                     mjcf_path, e);
        }
      }
      if (removed.empty()) ThrowError("{}: MuJoCo 2.2.2: {}", mjcf_path, msg);
      report.dropped.push_back(fmt::format("{} <{}> element(s) (MuJoCo 2.2.2 does not know them)", removed.size(), e));
      for (xmlNode* n : removed) {
        xmlUnlinkNode(n);
        xmlFreeNode(n);
      }
      removed.clear();
      continue;
    }
    ThrowError("{}: does not compile with MuJoCo 2.2.2 after the translations (written to {}): {}", mjcf_path,
               report.mjcf_out, msg);
  }
  if (model == nullptr) ThrowError("{}: still does not compile after 50 rounds of dropping", mjcf_path);
  struct ModelGuard {
    mjModel* m;
    ~ModelGuard() { mj_deleteModel(m); }
  } model_guard{model};
  const mjModel* m = model;

  // 6. The RobotSpec.
  config::RobotSpec spec;
  spec.set_name(name);
  spec.set_mjcf(name + ".xml");
  int free_joint = -1;
  for (int j = 0; j < m->njnt && free_joint < 0; ++j) {
    if (m->jnt_type[j] == mjJNT_FREE) free_joint = j;
  }
  if (free_joint < 0) ThrowError("{}: no free joint: heft's robots have a floating base", mjcf_path);
  auto obj_name = [&](mjtObj type, int id) {
    const char* s = mj_id2name(m, type, id);
    return std::string(s != nullptr ? s : "");
  };
  if (obj_name(mjOBJ_JOINT, free_joint).empty()) {
    ThrowError("{}: the free joint has no name: name it (the RobotSpec's root_joint)", mjcf_path);
  }
  spec.set_root_joint(obj_name(mjOBJ_JOINT, free_joint));
  spec.set_root_body(obj_name(mjOBJ_BODY, m->jnt_bodyid[free_joint]));
  if (m->nu == 0) ThrowError("{}: no actuators", mjcf_path);
  const int key = mj_name2id(m, mjOBJ_KEY, "home");
  const double* qpos = key >= 0 ? m->key_qpos + key * m->nq : m->qpos0;
  bool limits_missing = false;
  std::vector<std::string> not_motors;
  for (int a = 0; a < m->nu; ++a) {
    if (m->actuator_trntype[a] != mjTRN_JOINT) {
      ThrowError("{}: actuator {} ('{}') does not drive a joint: heft drives joints", mjcf_path, a,
                 obj_name(mjOBJ_ACTUATOR, a));
    }
    const int j = m->actuator_trnid[2 * a];
    auto* js = spec.add_joints();
    js->set_name(obj_name(mjOBJ_JOINT, j));
    js->set_actuator(obj_name(mjOBJ_ACTUATOR, a));
    if (js->name().empty() || js->actuator().empty()) {
      ThrowError("{}: actuator {} or its joint has no name: name both", mjcf_path, a);
    }
    // A plain motor's ctrlrange is the torque limit.
    if (!IsPlainMotor(m, a)) {
      not_motors.push_back(js->actuator());
    } else if (m->actuator_ctrllimited[a]) {
      js->set_torque_limit_nm(std::max(std::abs(m->actuator_ctrlrange[2 * a]), std::abs(m->actuator_ctrlrange[2 * a + 1])));
    } else {
      limits_missing = true;
    }
    js->set_armature(m->dof_armature[m->jnt_dofadr[j]]);
    const double q = qpos[m->jnt_qposadr[j]];
    js->set_default_pos(q);
    js->set_init_pos(q);
  }
  for (int s = 0; s < m->nsite; ++s) {
    std::string n = obj_name(mjOBJ_SITE, s);
    std::transform(n.begin(), n.end(), n.begin(), ::tolower);
    if (n.find("imu") != std::string::npos) {
      spec.set_imu_site(obj_name(mjOBJ_SITE, s));
      break;
    }
  }
  for (int b = 0; b < m->nbody; ++b) {
    std::string n = obj_name(mjOBJ_BODY, b);
    std::transform(n.begin(), n.end(), n.begin(), ::tolower);
    if (n.find("head") != std::string::npos) {
      spec.set_head_body(obj_name(mjOBJ_BODY, b));
      break;
    }
  }
  report.total_mass_kg = mj_getTotalmass(model);
  spec.set_total_mass_kg(report.total_mass_kg);
  report.num_joints = m->nu;
  report.todo = {"joints.kp", "joints.kd", "joints.action_scale", "keypoint_bodies", "payload_bodies",
                 "foot_bodies", "termination_keypoints", "standing_root_height_m"};
  if (limits_missing) report.todo.push_back("joints.torque_limit_nm (actuators without ctrlrange)");
  if (!not_motors.empty()) {
    std::string list;
    for (const auto& a : not_motors) list += (list.empty() ? "" : " ") + a;
    report.todo.push_back("actuators to rewrite as plain <motor>s (heft sends torques; these are not: " + list + ")");
  }
  if (spec.imu_site().empty()) report.todo.push_back("imu_site (no site named *imu*)");
  if (spec.head_body().empty()) report.todo.push_back("head_body (no body named *head*)");
  report.todo.push_back(key >= 0 ? "joints.default_pos (from keyframe 'home': check it)"
                                 : "joints.default_pos (qpos0: no keyframe 'home')");
  for (const auto& t : report.todo) spec.add_todo(t);
  {
    std::ofstream f(report.spec_out);
    f << "# " << name << ": written by heft robot import from " << source.string() << ".\n"
      << "# Fill in the fields listed under todo (gains, action scales, keypoints, ...), then delete each\n"
      << "# todo line: RobotModel refuses this spec while todo names anything.\n"
      << TextProtoString(spec);
    if (!f) ThrowError("{}: cannot write the RobotSpec", report.spec_out);
  }
  std::ofstream report_file(report.report_out);
  report_file << report.Describe();
  if (!report_file) ThrowError("{}: cannot write the import report", report.report_out);
  return report;
}

}  // namespace heft

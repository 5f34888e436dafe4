// Retargeting: config loading and its errors; a robot's own motion
// retargeted onto itself (identity expectations); the ground shift against
// a floating or sunken source; the CMU file 131_01.bvh onto G1 and L7.
#include "heft/motion/retarget.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/common/paths.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/bvh.h"
#include "heft/robot/robot_state.h"
#include "tests/motion/styled_bvh.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

std::shared_ptr<const RobotModel> Robot(const std::string& name) {
  static std::shared_ptr<const RobotModel> g1, l7;
  auto& slot = name == "g1" ? g1 : l7;
  if (!slot) slot = RobotModel::Load(testing::RobotSpec(name));
  return slot;
}

template <typename F>
std::string ErrorOf(F body) {
  try {
    body();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// A source motion made of a robot clip's own bodies: every body but the
// world is a joint (same name and parent), at its FK pose, raised by dz.
HumanMotion MotionFromClip(const RobotModel& robot, const Clip& clip, double dz) {
  const mjModel* m = robot.model();
  HumanMotion h;
  h.name = clip.name;
  h.fps = clip.fps;
  h.num_frames = clip.num_frames;
  for (int b = 1; b < m->nbody; ++b) {
    h.joint_names.push_back(mj_id2name(m, mjOBJ_BODY, b));
    h.parents.push_back(m->body_parentid[b] - 1);
  }
  mjData* d = mj_makeData(m);
  for (int f = 0; f < clip.num_frames; ++f) {
    WriteRobotQpos(robot, &clip.root_pos[3 * f], &clip.root_quat[4 * f], &clip.joint_pos[f * clip.num_joints()], d);
    mj_kinematics(m, d);
    for (int b = 1; b < m->nbody; ++b) {
      for (int i = 0; i < 3; ++i) h.positions.push_back(d->xpos[3 * b + i] + (i == 2 ? dz : 0.0));
      for (int i = 0; i < 4; ++i) h.rotations.push_back(d->xquat[4 * b + i]);
    }
  }
  mj_deleteData(d);
  return h;
}

// The cmu_to_g1 pairs with the G1 bodies as their own sources.
config::RetargetConfig G1SelfConfig() {
  config::RetargetConfig c;
  c.set_source_skeleton("g1_self");
  c.set_robot("g1");
  c.set_source_root("pelvis");
  c.set_ik_iterations(5);
  for (const char* body :
       {"pelvis", "left_hip_roll_link", "left_knee_link", "left_ankle_roll_link", "left_ankle_roll_link_toe",
        "right_hip_roll_link", "right_knee_link", "right_ankle_roll_link", "right_ankle_roll_link_toe", "torso_link",
        "head_mimic", "left_shoulder_roll_link", "left_elbow_link", "left_wrist_yaw_link", "left_hand_mimic",
        "right_shoulder_roll_link", "right_elbow_link", "right_wrist_yaw_link", "right_hand_mimic"}) {
    auto* p = c.add_pairs();
    p->set_source(body);
    p->set_robot_body(body);
  }
  return c;
}

// Every joint of every frame inside its range, checked on the clip itself.
int CountOutOfRange(const RobotModel& robot, const Clip& clip) {
  int n = 0;
  for (int f = 0; f < clip.num_frames; ++f) {
    for (int j = 0; j < clip.num_joints(); ++j) {
      const double q = clip.joint_pos[f * clip.num_joints() + j];
      if (q < robot.joint_lower()[j] || q > robot.joint_upper()[j]) ++n;
    }
  }
  return n;
}

std::string WriteFile(const testing::TempDir& dir, const std::string& name, const std::string& text) {
  const std::string path = dir.File(name);
  std::ofstream(path) << text;
  return path;
}

TEST(RetargetConfig, LoadsTheShippedCmuConfigs) {
  for (const char* robot : {"g1", "l7"}) {
    const auto c = LoadRetargetConfig(SourcePath(std::string("configs/retarget/cmu_to_") + robot + ".textproto"));
    EXPECT_EQ(c.robot(), robot);
    EXPECT_EQ(c.source_root(), "Hips");
    EXPECT_GE(c.pairs_size(), 15);
  }
}

TEST(RetargetConfig, PairWithoutSourceOrRobotBodyNamesFileAndField) {
  testing::TempDir dir;
  std::string path = WriteFile(dir, "a.textproto",
                               "pairs { source: \"Hips\" robot_body: \"pelvis\" }\n"
                               "pairs { robot_body: \"left_knee_link\" }\n");
  std::string message = ErrorOf([&] { LoadRetargetConfig(path); });
  EXPECT_NE(message.find(path + ": field pairs[1].source: missing"), std::string::npos) << message;
  path = WriteFile(dir, "b.textproto", "pairs { source: \"Hips\" }\n");
  message = ErrorOf([&] { LoadRetargetConfig(path); });
  EXPECT_NE(message.find(path + ": field pairs[0].robot_body: missing"), std::string::npos) << message;
  path = WriteFile(dir, "c.textproto", "pairs { source: \"Hips\" robot_body: \"pelvis\" offset_m: [1, 2] }\n");
  message = ErrorOf([&] { LoadRetargetConfig(path); });
  EXPECT_NE(message.find("field pairs[0].offset_m: 2 values (expected 0 or 3)"), std::string::npos) << message;
  message = ErrorOf([&] { LoadRetargetConfig(dir.File("missing.textproto")); });
  EXPECT_NE(message.find("missing.textproto"), std::string::npos) << message;
}

TEST(Retarget, UnknownJointBodyOrRobotIsNamedWithItsField) {
  const auto robot = Robot("g1");
  const HumanMotion h = MotionFromClip(*robot, MakeStandingClip(*robot, 0.2), 0.0);
  config::RetargetConfig c = G1SelfConfig();
  c.mutable_pairs(2)->set_source("LeftKnee");
  std::string message = ErrorOf([&] { Retarget(*robot, h, c, nullptr); });
  EXPECT_NE(message.find("field pairs[2].source: 'LeftKnee' is not a joint of motion"), std::string::npos)
      << message;
  c = G1SelfConfig();
  c.mutable_pairs(3)->set_robot_body("left_foot");
  message = ErrorOf([&] { Retarget(*robot, h, c, nullptr); });
  EXPECT_NE(message.find("field pairs[3].robot_body: 'left_foot' is not a body of robot 'g1'"), std::string::npos)
      << message;
  c = G1SelfConfig();
  message = ErrorOf([&] { Retarget(*Robot("l7"), h, c, nullptr); });
  EXPECT_NE(message.find("field robot: 'g1', but retargeting onto robot 'l7'"), std::string::npos) << message;
}

TEST(Retarget, RobotMotionRetargetedOntoItselfIsReproduced) {
  // Source = G1's own squat-and-sway clip (feet flat on the floor, arms and
  // waist swinging): the leg scale is 1, every target is the body's own
  // position, so the output must match the input.
  const auto robot = Robot("g1");
  const Clip source = MakeSquatSwayClip(*robot, 4.0);
  const HumanMotion h = MotionFromClip(*robot, source, 0.0);
  std::vector<std::pair<int, int>> calls;
  RetargetQuality q;
  const Clip clip = Retarget(*robot, h, G1SelfConfig(), &q, [&](int done, int total) { calls.emplace_back(done, total); });
  ASSERT_EQ(clip.num_frames, source.num_frames);
  EXPECT_DOUBLE_EQ(clip.fps, 50.0);
  clip.Validate();
  // Leg length ratio 1, up to the ankle-pitch offset (knee to ankle-roll
  // distance changes 0.1% with the ankle pitch the squat uses).
  EXPECT_NEAR(q.scale, 1.0, 2e-3);
  EXPECT_LT(q.mean_keypoint_error_m, 0.005) << q.Summary();
  EXPECT_LT(q.max_penetration_m, 1e-9);
  EXPECT_LT(q.max_contact_float_m, 0.002);
  EXPECT_LT(q.foot_skate_mps, 0.005);
  EXPECT_EQ(q.joint_limit_violations, 0);
  EXPECT_EQ(CountOutOfRange(*robot, clip), 0);
  int contact = 0;
  double keypoint_error = 0;
  for (int f = 0; f < clip.num_frames; ++f) {
    EXPECT_NEAR(clip.root_pos[3 * f + 2], source.root_pos[3 * f + 2], 0.005) << "frame " << f;
    contact += clip.foot_contact[2 * f] + clip.foot_contact[2 * f + 1];
    for (int k = 0; k < clip.num_bodies(); ++k) {
      keypoint_error += (Vec3From(&clip.body_pos[(f * clip.num_bodies() + k) * 3]) -
                         Vec3From(&source.body_pos[(f * clip.num_bodies() + k) * 3]))
                            .norm();
    }
  }
  EXPECT_GE(contact, 2 * clip.num_frames * 95 / 100);  // feet never move
  EXPECT_LT(keypoint_error / (clip.num_frames * clip.num_bodies()), 0.005);
  // Progress: one call per frame per pass, ending at (2T, 2T).
  ASSERT_EQ(calls.size(), 2u * clip.num_frames);
  EXPECT_EQ(calls.back(), std::make_pair(2 * clip.num_frames, 2 * clip.num_frames));
}

TEST(Retarget, FloatingOrSunkenSourceStillPutsTheFeetOnTheFloor) {
  // The same source 10 cm in the air or 5 cm under the floor: no fixed
  // ground offset, so the root heights come out as for the grounded source.
  const auto robot = Robot("g1");
  const Clip source = MakeSquatSwayClip(*robot, 2.0);
  RetargetQuality q0;
  const Clip grounded = Retarget(*robot, MotionFromClip(*robot, source, 0.0), G1SelfConfig(), &q0);
  for (double dz : {0.10, -0.05}) {
    RetargetQuality q;
    const Clip clip = Retarget(*robot, MotionFromClip(*robot, source, dz), G1SelfConfig(), &q);
    EXPECT_LT(q.max_penetration_m, 1e-9) << "dz " << dz;
    EXPECT_LT(q.max_contact_float_m, 0.002) << "dz " << dz;
    for (int f = 0; f < clip.num_frames; ++f) {
      EXPECT_NEAR(clip.root_pos[3 * f + 2], grounded.root_pos[3 * f + 2], 0.001) << "dz " << dz << " frame " << f;
    }
  }
}

std::string CmuPath() { return SourceDir() + "/data/mocap/cmu/131_01.bvh"; }

// 131_01 ("Start Walk Stop", Michael-Jackson style: wide stance, kicks, a
// deep squat, leaning back) onto a robot. Thresholds, against measured
// values (G1 / L7) when written:
// - mean keypoint error < 3 cm (1.7 / 1.8 cm): what remains is proportion
//   mismatch no joint motion removes (hip width, thigh/shank ratio) and
//   joint limits this dance reaches (G1 ankle roll +-15 deg in the wide
//   stance, L7 waist pitch >= -5 deg when leaning back); an arm stuck in a
//   wrong IK branch gave 4.6 cm.
// - foot skate < 3 cm/s (1.3 / 0.7 cm/s): contact feet are held in xy over
//   each contact segment; following the source foot alone gave 8.5 cm/s.
// - penetration <= 1 mm (0) and contact float <= 1 cm (2 / 5 mm, in the deep
//   squat with the ankles at their limits).
void RetargetCmu(const std::string& name) {
  if (!std::filesystem::exists(CmuPath())) GTEST_SKIP() << "CMU sample not found at " << CmuPath();
  const auto robot = Robot(name);
  const HumanMotion human = BvhToHumanMotion(LoadBvhFile(CmuPath()), BvhImportOptions{});
  const auto config = LoadRetargetConfig(SourcePath("configs/retarget/cmu_to_" + name + ".textproto"));
  RetargetQuality q;
  const auto start = std::chrono::steady_clock::now();
  const Clip clip = Retarget(*robot, human, config, &q);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("[ %s ] %s; %.0f frames/s\n", name.c_str(), q.Summary().c_str(), clip.num_frames / seconds);
  ::testing::Test::RecordProperty("quality", q.Summary());

  ASSERT_EQ(clip.num_frames, 414);
  EXPECT_DOUBLE_EQ(clip.fps, 50.0);
  clip.Validate();
  EXPECT_EQ(q.frames, 414);
  EXPECT_LT(q.mean_keypoint_error_m, 0.03);
  EXPECT_LE(q.max_penetration_m, 0.001);
  EXPECT_LE(q.max_contact_float_m, 0.01);
  EXPECT_LT(q.foot_skate_mps, 0.03);
  EXPECT_EQ(q.joint_limit_violations, 0);
  EXPECT_EQ(CountOutOfRange(*robot, clip), 0);
  EXPECT_GT(q.joint_limit_hits, 0);  // this dance reaches limits; they hold
  // A robot smaller than the subject: scale from the leg lengths.
  EXPECT_GT(q.scale, 0.5);
  EXPECT_LT(q.scale, 0.9);
  // Walking: each foot is in contact for a good part of the clip, and the
  // robot walks forward (+x) like the subject, about 3.2 m * scale.
  int contact[2] = {0, 0};
  for (int f = 0; f < clip.num_frames; ++f) {
    for (int s = 0; s < 2; ++s) contact[s] += clip.foot_contact[2 * f + s];
  }
  EXPECT_GT(contact[0], clip.num_frames / 4);
  EXPECT_GT(contact[1], clip.num_frames / 4);
  const double walked = clip.root_pos[3 * (clip.num_frames - 1)] - clip.root_pos[0];
  EXPECT_NEAR(walked, 3.21 * q.scale, 0.3);
}

TEST(RetargetCmu, Walk131_01OntoG1) { RetargetCmu("g1"); }
TEST(RetargetCmu, Walk131_01OntoL7) { RetargetCmu("l7"); }

// The shipped CMU clip with its joints renamed into the other common CMU
// naming (Hips, LeftUpLeg, LeftLeg, ..., Spine, LeftArm, LeftForeArm, ...),
// or into names no map knows.
std::string RenamedCmuBvh(const std::map<std::string, std::string>& names) {
  std::ifstream in(SourcePath("data/mocap/cmu/131_01.bvh"));
  std::string line, out;
  while (std::getline(in, line)) {
    for (const char* kw : {"ROOT ", "JOINT "}) {
      const auto p = line.find(kw);
      if (p == std::string::npos) continue;
      std::string name = line.substr(p + std::strlen(kw));
      std::string tail;
      while (!name.empty() && std::isspace(static_cast<unsigned char>(name.back()))) {
        tail.insert(tail.begin(), name.back());
        name.pop_back();
      }
      const auto it = names.find(name);
      if (it != names.end()) line = line.substr(0, p + std::strlen(kw)) + it->second + tail;
    }
    out += line + "\n";
  }
  return out;
}

const std::map<std::string, std::string> kCmuHipsNaming = {
    {"LeftHip", "LeftUpLeg"},       {"LeftKnee", "LeftLeg"},         {"LeftAnkle", "LeftFoot"},
    {"LeftToe", "LeftToeBase"},     {"RightHip", "RightUpLeg"},      {"RightKnee", "RightLeg"},
    {"RightAnkle", "RightFoot"},    {"RightToe", "RightToeBase"},    {"lowerback", "LowerBack"},
    {"Chest", "Spine"},             {"Chest2", "Spine1"},            {"lowerneck", "Neck"},
    {"Neck", "Neck1"},              {"LeftCollar", "LeftShoulder"},  {"LeftShoulder", "LeftArm"},
    {"LeftElbow", "LeftForeArm"},   {"LeftWrist", "LeftHand"},       {"lhand", "LeftFingerBase"},
    {"LFingers", "LeftHandIndex1"}, {"RightCollar", "RightShoulder"}, {"RightShoulder", "RightArm"},
    {"RightElbow", "RightForeArm"}, {"RightWrist", "RightHand"},     {"rhand", "RightFingerBase"},
    {"RFingers", "RightHandIndex1"}};

HumanMotion FirstFrames(HumanMotion m, int frames) {
  const int j = m.num_joints();
  m.num_frames = std::min(m.num_frames, frames);
  m.positions.resize(static_cast<size_t>(m.num_frames) * j * 3);
  m.rotations.resize(static_cast<size_t>(m.num_frames) * j * 4);
  return m;
}

TEST(RetargetMaps, TheMapIsPickedFromTheSkeletonAndBothCmuNamingsRetargetAlike) {
  const std::string maps = SourcePath("configs/retarget");
  for (const char* robot_name : {"g1", "l7"}) {
    auto robot = RobotModel::Load(testing::RobotSpec(robot_name));
    HumanMotion original = BvhToHumanMotion(LoadBvhFile(SourcePath("data/mocap/cmu/131_01.bvh")), {});
    HumanMotion renamed = BvhToHumanMotion(ParseBvh(RenamedCmuBvh(kCmuHipsNaming), "renamed.bvh"), {});
    std::string chosen_original, chosen_renamed;
    const auto rc_original = PickRetargetConfig(original, robot_name, maps, &chosen_original, robot.get());
    const auto rc_renamed = PickRetargetConfig(renamed, robot_name, maps, &chosen_renamed, robot.get());
    EXPECT_EQ(std::filesystem::path(chosen_original).filename().string(), std::string("cmu_to_") + robot_name + ".textproto");
    EXPECT_EQ(std::filesystem::path(chosen_renamed).filename().string(),
              std::string("cmu_hips_to_") + robot_name + ".textproto");
    // The same skeleton under other names gives the same robot motion.
    original = FirstFrames(original, 60);
    renamed = FirstFrames(renamed, 60);
    RetargetQuality qa, qb;
    const Clip a = Retarget(*robot, original, rc_original, &qa);
    const Clip b = Retarget(*robot, renamed, rc_renamed, &qb);
    ASSERT_EQ(a.joint_pos.size(), b.joint_pos.size());
    EXPECT_EQ(a.joint_pos, b.joint_pos) << robot_name;
    EXPECT_EQ(a.root_pos, b.root_pos) << robot_name;
    EXPECT_DOUBLE_EQ(qa.mean_keypoint_error_m, qb.mean_keypoint_error_m);
  }
}

// A styled 131_01 (tests/motion/styled_bvh.h) retargeted onto `robot` with
// the map PickRetargetConfig chose: as good as CMU's own (RetargetCmu's
// thresholds: mean keypoint error < 3 cm, penetration <= 1 cm, no joint
// outside its range), walking forward (+x) as the subject does, about
// 3.2 m * scale, and upright. `label` names it in the printed summary.
void ExpectARetargetAsGoodAsCmus(const RobotModel& robot, const Clip& clip, const RetargetQuality& q,
                                 const std::string& label) {
  const std::string& name = robot.name();
  std::printf("[ %s %s ] %s\n", name.c_str(), label.c_str(), q.Summary().c_str());
  clip.Validate();
  EXPECT_LT(q.mean_keypoint_error_m, 0.03) << name;
  EXPECT_LE(q.max_penetration_m, 0.01) << name;
  EXPECT_EQ(q.joint_limit_violations, 0) << name;
  EXPECT_EQ(CountOutOfRange(robot, clip), 0) << name;
  const int last = clip.num_frames - 1;
  EXPECT_NEAR(clip.root_pos[3 * last] - clip.root_pos[0], 3.21 * q.scale, 0.4) << name;
  for (int f = 0; f < clip.num_frames; f += 25) {
    const Vec3 up = QuatFromWxyz(&clip.root_quat[4 * f]) * Vec3::UnitZ();
    EXPECT_GT(up[2], 0.85) << name << " frame " << f;
  }
}

// LaFAN1: a LaFAN1-style file made from 131_01 (the Ubisoft names and
// tree, Y-up, centimetres, 30 fps, CRLF, End Sites on their joints, the root
// OFFSET at the first frame, a rest pose that is not upright;
// tests/motion/styled_bvh.h). The map is picked from the skeleton,
// the unit guess scales from the first frame's pose, the root frame comes
// from the skeleton's axes, and the retarget is as good as CMU's own
// (thresholds as RetargetCmu's: mean keypoint error < 3 cm, penetration
// <= 1 cm, no joint outside its range). With the root joint's own frame
// (the CMU maps' setting) the robot would stand on its side: that arm is
// measured too, so the test shows what the setting does.
TEST(RetargetMaps, ALafan1StyleBvhPicksItsMapAndRetargetsAsWellAsTheCmuOriginal) {
  BvhImportOptions thirty;
  thirty.target_fps = 30;
  const HumanMotion cmu30 = BvhToHumanMotion(LoadBvhFile(CmuPath()), thirty);
  const std::string text = testing::Lafan1StyleBvh(cmu30);
  ASSERT_NE(text.find("\r\n"), std::string::npos);
  ASSERT_NE(text.find("CHANNELS 3 Zrotation Yrotation Xrotation"), std::string::npos);
  testing::TempDir dir;
  const std::string path = dir.File("lafan1_style_131_01.bvh");
  std::ofstream(path, std::ios::binary) << text;
  const BvhMotion bvh = LoadBvhFile(path);
  EXPECT_EQ(bvh.joints.size(), 27u);  // 22 joints and 5 End Sites
  EXPECT_NE(bvh.joints[0].offset[0], 0.0);  // the root OFFSET is the first frame's position, as LaFAN1's
  EXPECT_NEAR(bvh.frame_time_s, 1.0 / 30, 1e-6);
  const HumanMotion human = BvhToHumanMotion(bvh, {});
  EXPECT_DOUBLE_EQ(human.fps, 50.0);
  // The rest pose lies flat, so the unit guess came from the first frame:
  // the first frame stands about 1.7 m tall.
  double lo = 1e9, hi = -1e9;
  for (int j = 0; j < human.num_joints(); ++j) {
    lo = std::min(lo, human.Position(0, j)[2]);
    hi = std::max(hi, human.Position(0, j)[2]);
  }
  EXPECT_NEAR(hi - lo, 1.7, 0.05);
  {
    // Read back at its own rate and unit, the file puts its joints where
    // the CMU joints it was made from are (in the first frame, where the
    // spine's and clavicles' first-frame placement is exact).
    BvhImportOptions o;
    o.unit_scale_m = 0.01;
    o.target_fps = 30;
    const HumanMotion back = BvhToHumanMotion(bvh, o);
    for (const auto& [a, b] : std::vector<std::pair<const char*, const char*>>{
             {"Hips", "Hips"}, {"LeftUpLeg", "LeftHip"}, {"LeftFoot", "LeftAnkle"}, {"RightToe", "RightToe"},
             {"Head", "Head"}, {"LeftHand", "LeftWrist"}, {"RightArm", "RightShoulder"}}) {
      const Vec3 p = Vec3From(back.Position(0, back.JointIndex(a)));
      const Vec3 q = Vec3From(cmu30.Position(0, cmu30.JointIndex(b)));
      EXPECT_LT((p - q).norm(), 2e-3) << a;
    }
  }
  const std::string maps = SourcePath("configs/retarget");
  for (const char* robot_name : {"g1", "l7"}) {
    auto robot = RobotModel::Load(testing::RobotSpec(robot_name));
    std::string chosen;
    config::RetargetConfig rc = PickRetargetConfig(human, robot_name, maps, &chosen, robot.get());
    EXPECT_EQ(std::filesystem::path(chosen).filename().string(), std::string("lafan1_to_") + robot_name + ".textproto");
    RetargetQuality q;
    const Clip clip = Retarget(*robot, human, rc, &q);
    ExpectARetargetAsGoodAsCmus(*robot, clip, q, "LaFAN1-style");
    // The root frame comes from the skeleton, not the first frame's pose:
    // the clip cut to start 3 s in (mid-walk, leaning) gives the same root
    // orientations at the same frames.
    const int start = 150, count = 150;
    HumanMotion window = human;
    window.num_frames = count;
    const int nj = human.num_joints();
    window.positions.assign(human.positions.begin() + static_cast<size_t>(start) * nj * 3,
                            human.positions.begin() + static_cast<size_t>(start + count) * nj * 3);
    window.rotations.assign(human.rotations.begin() + static_cast<size_t>(start) * nj * 4,
                            human.rotations.begin() + static_cast<size_t>(start + count) * nj * 4);
    const Clip cut = Retarget(*robot, window, rc, nullptr);
    // (The cut's first frames are solved cold, from the init pose, so they
    // are compared from 0.1 s on.)
    double worst_deg = 0;
    for (int f = 5; f < count; ++f) {
      const Quat a = QuatFromWxyz(&cut.root_quat[4 * f]), b = QuatFromWxyz(&clip.root_quat[4 * (start + f)]);
      worst_deg = std::max(worst_deg, RelativeAngle(a, b) * 180.0 / M_PI);
    }
    EXPECT_LT(worst_deg, 1.0) << robot_name;
    std::printf("[ %s LaFAN1-style ] started 3 s in: root orientation within %.2f deg of the whole clip's\n",
                robot_name, worst_deg);
    rc.set_root_frame(config::RetargetConfig::ROOT_JOINT);
    RetargetQuality sideways;
    Retarget(*robot, FirstFrames(human, 100), rc, &sideways);
    EXPECT_GT(sideways.mean_keypoint_error_m, 2 * q.mean_keypoint_error_m) << robot_name;
    std::printf("[ %s LaFAN1-style, root joint's own frame ] %s\n", robot_name, sideways.Summary().c_str());
  }
}

// 100STYLE: a 100STYLE-style file made from 131_01 (the XSens skeleton's 23
// names and tree, Y-up, centimetres, 60 fps, LF, a rest pose that is not
// upright; tests/motion/styled_bvh.h). Its map is picked from the skeleton
// (the CMU original, which has every joint the L7 map's pairs name, still
// picks its own: skeleton_joints tells them apart), and the retarget is as
// good as CMU's own (the thresholds of the LaFAN1 case above).
TEST(RetargetMaps, AStyle100BvhPicksItsMapAndRetargetsAsWellAsTheCmuOriginal) {
  BvhImportOptions sixty;
  sixty.target_fps = 60;
  const HumanMotion cmu60 = BvhToHumanMotion(LoadBvhFile(CmuPath()), sixty);
  const std::string text = testing::Style100Bvh(cmu60);
  ASSERT_EQ(text.find("\r"), std::string::npos);
  testing::TempDir dir;
  const std::string path = dir.File("style100_131_01.bvh");
  std::ofstream(path, std::ios::binary) << text;
  const BvhMotion bvh = LoadBvhFile(path);
  EXPECT_EQ(bvh.joints.size(), 28u);  // 23 joints and 5 End Sites
  EXPECT_NEAR(bvh.frame_time_s, 1.0 / 60, 1e-6);
  const HumanMotion human = BvhToHumanMotion(bvh, {});
  {
    // Read back at its own rate and unit, its joints are where the CMU
    // joints it was made from are.
    BvhImportOptions o;
    o.unit_scale_m = 0.01;
    o.target_fps = 60;
    const HumanMotion back = BvhToHumanMotion(bvh, o);
    for (const auto& [a, b] : std::vector<std::pair<const char*, const char*>>{
             {"Hips", "Hips"}, {"LeftHip", "LeftHip"}, {"LeftAnkle", "LeftAnkle"}, {"RightToe", "RightToe"},
             {"Chest2", "Chest"}, {"Head", "Head"}, {"LeftWrist", "LeftWrist"}, {"RightShoulder", "RightShoulder"}}) {
      const Vec3 p = Vec3From(back.Position(0, back.JointIndex(a)));
      const Vec3 q = Vec3From(cmu60.Position(0, cmu60.JointIndex(b)));
      EXPECT_LT((p - q).norm(), 2e-3) << a;
    }
  }
  const std::string maps = SourcePath("configs/retarget");
  const HumanMotion cmu = BvhToHumanMotion(LoadBvhFile(CmuPath()), {});
  for (const char* robot_name : {"g1", "l7"}) {
    auto robot = RobotModel::Load(testing::RobotSpec(robot_name));
    std::string chosen;
    const config::RetargetConfig rc = PickRetargetConfig(human, robot_name, maps, &chosen, robot.get());
    EXPECT_EQ(std::filesystem::path(chosen).filename().string(), std::string("100style_to_") + robot_name + ".textproto");
    PickRetargetConfig(cmu, robot_name, maps, &chosen, robot.get());
    EXPECT_EQ(std::filesystem::path(chosen).filename().string(), std::string("cmu_to_") + robot_name + ".textproto");
    RetargetQuality q;
    const Clip clip = Retarget(*robot, human, rc, &q);
    ExpectARetargetAsGoodAsCmus(*robot, clip, q, "100STYLE-style");
  }
}

// skeleton_joints is what keeps a CMU file on the CMU map for L7: without
// it the 100STYLE map (no chest pair on L7) fits CMU's skeleton too, and
// the pick is refused as ambiguous. An empty entry is refused by name.
TEST(RetargetMaps, SkeletonJointsTellCmuFromStyle100OnL7) {
  const HumanMotion cmu = BvhToHumanMotion(LoadBvhFile(CmuPath()), {});
  testing::TempDir dir;
  for (const char* map : {"cmu_to_l7.textproto", "100style_to_l7.textproto"}) {
    std::filesystem::copy_file(SourcePath(std::string("configs/retarget/") + map), dir.File(map));
  }
  std::string chosen;
  PickRetargetConfig(cmu, "l7", dir.path(), &chosen);
  EXPECT_EQ(std::filesystem::path(chosen).filename().string(), "cmu_to_l7.textproto");
  config::RetargetConfig style100 = LoadRetargetConfig(dir.File("100style_to_l7.textproto"));
  ASSERT_GT(style100.skeleton_joints_size(), 0);
  style100.clear_skeleton_joints();
  std::ofstream(dir.File("100style_to_l7.textproto"), std::ios::trunc) << style100.DebugString();
  std::string msg;
  try {
    PickRetargetConfig(cmu, "l7", dir.path(), &chosen);
  } catch (const Error& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("2 retarget maps"), std::string::npos) << msg;
  style100.add_skeleton_joints("");
  std::ofstream(dir.File("100style_to_l7.textproto"), std::ios::trunc) << style100.DebugString();
  msg.clear();
  try {
    LoadRetargetConfig(dir.File("100style_to_l7.textproto"));
  } catch (const Error& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("field skeleton_joints[0]: empty"), std::string::npos) << msg;
}

TEST(RetargetMaps, AnUnknownSkeletonIsRefusedListingItsJointsAndTheKnownMaps) {
  HumanMotion odd = BvhToHumanMotion(
      ParseBvh(RenamedCmuBvh({{"LeftHip", "LThigh"}, {"RightHip", "RThigh"}}), "odd.bvh"), {});
  odd.name = "odd";
  try {
    PickRetargetConfig(odd, "g1", SourcePath("configs/retarget"), nullptr);
    FAIL() << "a skeleton no map fits was given one";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("motion 'odd': no retarget map"), std::string::npos) << what;
    EXPECT_NE(what.find("LThigh"), std::string::npos) << "its joints are listed\n" << what;
    EXPECT_NE(what.find("cmu_to_g1.textproto (skeleton 'cmu'): lacks LeftHip, RightHip"), std::string::npos) << what;
    EXPECT_NE(what.find("cmu_hips_to_g1.textproto (skeleton 'cmu_hips')"), std::string::npos) << what;
    EXPECT_NE(what.find("docs/motion_library.md"), std::string::npos) << what;
  }
}

// The skeleton's tree counts, not only its names: the CMU clip with its
// left knee and ankle names swapped has every joint the CMU map names, but
// a "knee" below the "ankle", so with the robot given no map fits, and the
// error says where the trees disagree.
TEST(RetargetMaps, ASkeletonWithTheRightNamesInAnotherTreeIsRefused) {
  HumanMotion swapped = BvhToHumanMotion(
      ParseBvh(RenamedCmuBvh({{"LeftKnee", "LeftAnkle"}, {"LeftAnkle", "LeftKnee"}}), "swapped.bvh"), {});
  swapped.name = "swapped";
  auto g1 = RobotModel::Load(testing::RobotSpec("g1"));
  std::string chosen;
  // By names alone it fits.
  PickRetargetConfig(swapped, "g1", SourcePath("configs/retarget"), &chosen);
  EXPECT_EQ(std::filesystem::path(chosen).filename().string(), "cmu_to_g1.textproto");
  const std::string what =
      testing::ErrorOf([&] { PickRetargetConfig(swapped, "g1", SourcePath("configs/retarget"), &chosen, g1.get()); });
  EXPECT_NE(what.find("motion 'swapped': no retarget map"), std::string::npos) << what;
  EXPECT_NE(what.find("cmu_to_g1.textproto (skeleton 'cmu'): has every joint it maps, in another tree: "
                      "left_knee_link is above left_ankle_roll_link on the robot, but LeftKnee is not above LeftAnkle "
                      "in the skeleton"),
            std::string::npos)
      << what;
}

// The other way round: the CMU clip with its left arm (collar down) hung
// under the left ankle keeps every name and every robot ancestor's joint
// above its descendants' on L7 (its map has no torso pair), but now the
// left hip is above the shoulder in the skeleton, which on the robot it is
// not.
TEST(RetargetMaps, AnArmHungUnderAFootIsRefused) {
  std::ifstream in(SourcePath("data/mocap/cmu/131_01.bvh"));
  std::string bvh((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // Cut the LeftCollar subtree out of its place and paste it into LeftAnkle.
  auto subtree_end = [&](size_t open) {  // the index after the '}' closing the block opened at `open`
    int depth = 0;
    for (size_t i = open; i < bvh.size(); ++i) {
      if (bvh[i] == '{') ++depth;
      if (bvh[i] == '}' && --depth == 0) return i + 1;
    }
    return std::string::npos;
  };
  const size_t collar = bvh.find("JOINT LeftCollar");
  ASSERT_NE(collar, std::string::npos);
  const size_t collar_start = bvh.rfind('\n', collar) + 1;
  const size_t collar_end = subtree_end(bvh.find('{', collar));
  const std::string arm = bvh.substr(collar_start, collar_end - collar_start);
  bvh.erase(collar_start, collar_end - collar_start);
  const size_t ankle = bvh.find("JOINT LeftAnkle");
  const size_t ankle_open = bvh.find('{', ankle);
  bvh.insert(ankle_open + 1, "\n" + arm);
  HumanMotion hung = BvhToHumanMotion(ParseBvh(bvh, "hung.bvh"), {});
  hung.name = "hung";
  ASSERT_GE(hung.JointIndex("LeftWrist"), 0);
  auto l7 = RobotModel::Load(testing::RobotSpec("l7"));
  const std::string what =
      testing::ErrorOf([&] { PickRetargetConfig(hung, "l7", SourcePath("configs/retarget"), nullptr, l7.get()); });
  EXPECT_NE(what.find("cmu_to_l7.textproto (skeleton 'cmu'): has every joint it maps, in another tree: LeftHip is "
                      "above LeftShoulder in the skeleton, but"),
            std::string::npos)
      << what;
}

TEST(RetargetMaps, TwoMapsThatFitAreRefusedAndAMapForAnotherRobotIsNamed) {
  testing::TempDir dir;
  std::filesystem::create_directories(dir.File("maps"));
  const std::string src = SourcePath("configs/retarget/cmu_to_g1.textproto");
  std::filesystem::copy_file(src, dir.File("maps/cmu_to_g1.textproto"));
  std::filesystem::copy_file(src, dir.File("maps/other_to_g1.textproto"));
  HumanMotion cmu = BvhToHumanMotion(LoadBvhFile(SourcePath("data/mocap/cmu/131_01.bvh")), {});
  try {
    PickRetargetConfig(cmu, "g1", dir.File("maps"), nullptr);
    FAIL() << "one of two fitting maps was taken";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("2 retarget maps"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("other_to_g1.textproto"), std::string::npos) << e.what();
  }
  std::filesystem::remove(dir.File("maps/other_to_g1.textproto"));
  std::filesystem::copy_file(SourcePath("configs/retarget/cmu_to_l7.textproto"), dir.File("maps/wrong_to_g1.textproto"));
  try {
    PickRetargetConfig(cmu, "g1", dir.File("maps"), nullptr);
    FAIL() << "an L7 map named for G1 was read";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("wrong_to_g1.textproto: field robot: 'l7'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(PickRetargetConfig(cmu, "g1", dir.File("absent"), nullptr), Error);
}

}  // namespace
}  // namespace heft

#include "heft/motion/npz.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>

#include "heft/common/error.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/procedural.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

std::shared_ptr<const RobotModel> G1() {
  static std::shared_ptr<const RobotModel> robot = RobotModel::Load(testing::RobotSpec("g1"));
  return robot;
}

// Bit-for-bit equality of two double arrays (memcmp, so -0.0 != 0.0).
void ExpectBitEqual(const std::vector<double>& a, const std::vector<double>& b, const char* what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0) << what;
}

// Runs `fn`, expects heft::Error and returns its message.
template <typename Fn>
std::string ErrorOf(Fn fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected heft::Error";
  return "";
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// Little-endian bytes of a double given by its bit pattern.
std::string Le64(uint64_t bits) {
  std::string s;
  for (int i = 0; i < 8; ++i) s.push_back(static_cast<char>((bits >> (8 * i)) & 0xff));
  return s;
}

// A v1.0 header exactly as numpy writes it: dict, spaces, newline, with the
// data starting at a multiple of 64 bytes.
std::string HandHeader(const std::string& dict) {
  std::string padded = dict;
  while ((10 + padded.size() + 1) % 64 != 0) padded += ' ';
  padded += '\n';
  std::string out("\x93NUMPY\x01\x00", 8);
  out.push_back(static_cast<char>(padded.size() & 0xff));
  out.push_back(static_cast<char>(padded.size() >> 8));
  return out + padded;
}

TEST(Npz, RoundTripIsBitEqual) {
  const auto robot = G1();
  const Clip clip = MakeSquatSwayClip(*robot, 2.0);
  testing::TempDir dir;
  const std::string path = dir.File("squat_sway.npz");
  WriteNpz(path, clip, robot->spec().root_body());

  for (const RobotModel* r : {robot.get(), static_cast<const RobotModel*>(nullptr)}) {
    const Clip back = ReadNpz(path, r);
    EXPECT_EQ(back.name, "squat_sway");
    EXPECT_EQ(back.fps, clip.fps);
    EXPECT_EQ(back.num_frames, clip.num_frames);
    EXPECT_EQ(back.joint_names, clip.joint_names);
    EXPECT_EQ(back.body_names, clip.body_names);
    ExpectBitEqual(back.root_pos, clip.root_pos, "root_pos");
    ExpectBitEqual(back.root_quat, clip.root_quat, "root_quat");
    ExpectBitEqual(back.root_lin_vel, clip.root_lin_vel, "root_lin_vel");
    ExpectBitEqual(back.root_ang_vel, clip.root_ang_vel, "root_ang_vel");
    ExpectBitEqual(back.joint_pos, clip.joint_pos, "joint_pos");
    ExpectBitEqual(back.joint_vel, clip.joint_vel, "joint_vel");
    ExpectBitEqual(back.body_pos, clip.body_pos, "body_pos");
    ExpectBitEqual(back.body_quat, clip.body_quat, "body_quat");
    ExpectBitEqual(back.body_lin_vel, clip.body_lin_vel, "body_lin_vel");
    ExpectBitEqual(back.body_ang_vel, clip.body_ang_vel, "body_ang_vel");
    EXPECT_EQ(back.foot_contact, clip.foot_contact);
  }

  // The layout: root first in body_names, [T, B+1, 3] body arrays.
  const NpzArrays arrays = ReadNpzArrays(path);
  EXPECT_EQ(arrays.at("body_names").strings.front(), "pelvis");
  EXPECT_EQ(arrays.at("body_pos_w").shape,
            (std::vector<int64_t>{clip.num_frames, robot->num_keypoints() + 1, 3}));
  EXPECT_EQ(arrays.at("joint_pos").descr, "<f8");
  EXPECT_EQ(arrays.at("foot_contact").descr, "|u1");
}

TEST(Npz, ReordersJointsAndPicksKeypointsByName) {
  const auto robot = G1();
  const Clip clip = MakeSquatSwayClip(*robot, 0.5);
  testing::TempDir dir;
  const std::string path = dir.File("clip.npz");
  WriteNpz(path, clip, "pelvis");
  // Reverse the joints and add an extra body, as other tools' files do.
  NpzArrays a = ReadNpzArrays(path);
  const int64_t t = clip.num_frames, nj = clip.num_joints(), nb = clip.num_bodies() + 1;
  for (const char* name : {"joint_pos", "joint_vel"}) {
    NpyArray& arr = a[name];
    for (int64_t f = 0; f < t; ++f) std::reverse(arr.values.begin() + f * nj, arr.values.begin() + (f + 1) * nj);
  }
  std::reverse(a["joint_names"].strings.begin(), a["joint_names"].strings.end());
  for (const char* name : {"body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w"}) {
    NpyArray& arr = a[name];
    const int64_t w = arr.shape[2];
    std::vector<double> v;
    for (int64_t f = 0; f < t; ++f) {
      v.insert(v.end(), arr.values.begin() + f * nb * w, arr.values.begin() + (f + 1) * nb * w);
      v.insert(v.end(), w, 0.5);  // the extra body
    }
    arr.values = v;
    arr.shape[1] = nb + 1;
  }
  a["body_names"].strings.push_back("extra_link");
  a["body_names"].shape = {nb + 1};
  WriteNpzArrays(path, a);

  const Clip back = ReadNpz(path, robot.get());
  EXPECT_EQ(back.joint_names, robot->joint_names());
  ExpectBitEqual(back.joint_pos, clip.joint_pos, "joint_pos");
  ExpectBitEqual(back.body_pos, clip.body_pos, "body_pos");
}

TEST(Npz, MissingArrayErrorNamesFileAndArray) {
  const auto robot = G1();
  testing::TempDir dir;
  const std::string path = dir.File("clip.npz");
  WriteNpz(path, MakeStandingClip(*robot, 0.2));
  NpzArrays a = ReadNpzArrays(path);
  a.erase("joint_vel");
  WriteNpzArrays(path, a);
  const std::string msg = ErrorOf([&] { ReadNpz(path, robot.get()); });
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  EXPECT_NE(msg.find("missing array 'joint_vel'"), std::string::npos) << msg;
}

TEST(Npz, WrongJointCountErrorNamesArrayAndRobot) {
  const auto robot = G1();
  testing::TempDir dir;
  const std::string path = dir.File("clip.npz");
  const Clip clip = MakeStandingClip(*robot, 0.2);
  WriteNpz(path, clip);
  NpzArrays a = ReadNpzArrays(path);
  a.erase("joint_names");
  for (const char* name : {"joint_pos", "joint_vel"}) {
    NpyArray& arr = a[name];
    std::vector<double> v;
    for (int f = 0; f < clip.num_frames; ++f) v.insert(v.end(), arr.values.begin() + f * 29, arr.values.begin() + f * 29 + 28);
    arr.values = v;
    arr.shape = {clip.num_frames, 28};
  }
  WriteNpzArrays(path, a);
  const std::string msg = ErrorOf([&] { ReadNpz(path, robot.get()); });
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  EXPECT_NE(msg.find("array 'joint_pos': shape (11, 28), expected (11, 29) for robot g1"), std::string::npos) << msg;

  // joint_vel with a shape different from joint_pos.
  a = ReadNpzArrays(path);
  a["joint_vel"].shape = {1, 11 * 28};
  WriteNpzArrays(path, a);
  const std::string msg2 = ErrorOf([&] { ReadNpz(path, nullptr); });
  EXPECT_NE(msg2.find("array 'joint_vel': shape (1, 308), expected (11, 28) as joint_pos"), std::string::npos) << msg2;
}

TEST(Npz, ParsesHandWrittenNpyBytes) {
  // [[1.0, -2.5], [0.5, 3.0]] as <f8.
  const std::string f8 = HandHeader("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2), }") +
                         Le64(0x3FF0000000000000ull) + Le64(0xC004000000000000ull) + Le64(0x3FE0000000000000ull) +
                         Le64(0x4008000000000000ull);
  ASSERT_EQ(f8.size(), 128u + 32u);
  const NpyArray a = ParseNpy(f8, "hand.npy");
  EXPECT_EQ(a.shape, (std::vector<int64_t>{2, 2}));
  EXPECT_EQ(a.values, (std::vector<double>{1.0, -2.5, 0.5, 3.0}));
  // heft writes the same bytes numpy does.
  EXPECT_EQ(SerializeNpy(a), f8);

  // A 0-d int64 scalar (fps as some tools write it) and a (1,) int32.
  const NpyArray fps = ParseNpy(HandHeader("{'descr': '<i8', 'fortran_order': False, 'shape': (), }") +
                                    Le64(static_cast<uint64_t>(30)), "fps.npy");
  EXPECT_TRUE(fps.shape.empty());
  EXPECT_EQ(fps.values, std::vector<double>{30.0});
  const NpyArray i4 = ParseNpy(HandHeader("{'descr': '<i4', 'fortran_order': False, 'shape': (1,), }") +
                                   std::string("\xfe\xff\xff\xff", 4), "i4.npy");
  EXPECT_EQ(i4.values, std::vector<double>{-2.0});

  // <f4 0.25 = 0x3E800000; |u1 [0, 1, 7].
  const NpyArray f4 = ParseNpy(HandHeader("{'descr': '<f4', 'fortran_order': False, 'shape': (1,), }") +
                                   std::string("\x00\x00\x80\x3e", 4), "f4.npy");
  EXPECT_EQ(f4.values, std::vector<double>{0.25});
  const NpyArray u1 = ParseNpy(HandHeader("{'descr': '|u1', 'fortran_order': False, 'shape': (3,), }") +
                                   std::string("\x00\x01\x07", 3), "u1.npy");
  EXPECT_EQ(u1.values, (std::vector<double>{0, 1, 7}));

  // <U3 ["ab", "xyz"] in UTF-32LE, NUL padded.
  const std::string u3_data("a\0\0\0b\0\0\0\0\0\0\0x\0\0\0y\0\0\0z\0\0\0", 24);
  const NpyArray u3 =
      ParseNpy(HandHeader("{'descr': '<U3', 'fortran_order': False, 'shape': (2,), }") + u3_data, "names.npy");
  EXPECT_EQ(u3.strings, (std::vector<std::string>{"ab", "xyz"}));
  EXPECT_EQ(SerializeNpy(u3).substr(128), u3_data);
}

TEST(Npz, RejectsBadNpyHeaders) {
  const std::string data = Le64(0);
  EXPECT_NE(ErrorOf([&] {
              ParseNpy(HandHeader("{'descr': '<f8', 'fortran_order': True, 'shape': (1,), }") + data, "x.npy");
            }).find("x.npy: fortran_order is True"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              ParseNpy(HandHeader("{'descr': '>f8', 'fortran_order': False, 'shape': (1,), }") + data, "x.npy");
            }).find("x.npy: unsupported dtype '>f8'"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              ParseNpy(HandHeader("{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }") + data, "x.npy");
            }).find("x.npy: data has 8 bytes, expected 16 for shape (2,)"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ParseNpy("PK\x03\x04 not npy", "x.npy"); }).find("x.npy: not an .npy array"),
            std::string::npos);
}

TEST(Npz, UnsupportedDtypeInArchiveNamesFileAndArray) {
  const auto robot = G1();
  testing::TempDir dir;
  const std::string path = dir.File("clip.npz");
  NpzArrays a;
  NpyArray c;
  c.descr = "<U0";
  c.shape = {1};
  c.strings = {"x"};
  a["fps"] = c;  // a string fps
  WriteNpzArrays(path, a);
  const std::string msg = ErrorOf([&] { ReadNpz(path, robot.get()); });
  EXPECT_NE(msg.find(path + ": array 'fps': dtype <U1"), std::string::npos) << msg;
}

TEST(Npz, CorruptArchiveErrorNamesFile) {
  const auto robot = G1();
  testing::TempDir dir;
  const std::string garbage = dir.File("garbage.npz");
  WriteBytes(garbage, "this is not a zip archive at all");
  const std::string msg = ErrorOf([&] { ReadNpz(garbage, robot.get()); });
  EXPECT_NE(msg.find(garbage + ": not a readable npz (zip) archive"), std::string::npos) << msg;

  // A valid archive cut in half.
  const std::string cut = dir.File("cut.npz");
  WriteNpz(cut, MakeStandingClip(*robot, 0.5));
  std::ifstream in(cut, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  WriteBytes(cut, bytes.substr(0, bytes.size() / 2));
  const std::string msg2 = ErrorOf([&] { ReadNpz(cut, robot.get()); });
  EXPECT_NE(msg2.find(cut + ": "), std::string::npos) << msg2;

  // A flipped byte inside an array's compressed data (the directory intact).
  const std::string flipped = dir.File("flipped.npz");
  std::string damaged = bytes;
  damaged[damaged.size() / 3] ^= 0x5a;
  WriteBytes(flipped, damaged);
  const std::string msg4 = ErrorOf([&] { ReadNpz(flipped, robot.get()); });
  EXPECT_NE(msg4.find(flipped + ": "), std::string::npos) << msg4;
  EXPECT_NE(msg4.find("array '"), std::string::npos) << msg4;

  const std::string msg3 = ErrorOf([&] { ReadNpz(dir.File("absent.npz"), robot.get()); });
  EXPECT_NE(msg3.find("absent.npz: cannot open npz: no such file"), std::string::npos) << msg3;
}

TEST(Npz, ReadsBeyondMimicStyleFileWithoutNames) {
  // int64 fps of shape (1,), float32 arrays, no names: shapes must match the robot.
  const auto robot = G1();
  const Clip clip = MakeSquatSwayClip(*robot, 0.4);
  testing::TempDir dir;
  const std::string path = dir.File("bm.npz");
  WriteNpz(path, clip);
  NpzArrays a = ReadNpzArrays(path);
  a.erase("joint_names");
  a.erase("body_names");
  a.erase("foot_contact");
  a["fps"].descr = "<i8";
  for (auto& [name, arr] : a) {
    if (name != "fps") arr.descr = "<f4";
  }
  WriteNpzArrays(path, a);
  const Clip back = ReadNpz(path, robot.get());
  EXPECT_EQ(back.fps, 50.0);
  EXPECT_EQ(back.joint_names, robot->joint_names());
  ASSERT_EQ(back.joint_pos.size(), clip.joint_pos.size());
  for (size_t i = 0; i < clip.joint_pos.size(); ++i) {
    EXPECT_EQ(back.joint_pos[i], static_cast<double>(static_cast<float>(clip.joint_pos[i])));
  }
  // Contacts relabeled from the feet: the squat keeps both feet planted.
  EXPECT_EQ(back.foot_contact, clip.foot_contact);
}

// A G1 file without names in BeyondMimic's layout: 29 joints, 30 bodies
// (the pelvis, then each joint's child link), in Isaac Lab's joint order or
// the MJCF's. Written here from a heft walk; the links that are heft
// keypoints get their true positions, the rest zeros.
NpzArrays G1FileWithoutNames(const RobotModel& robot, const Clip& clip, const std::vector<std::string>& order) {
  const int64_t t = clip.num_frames, nj = clip.num_joints(), nb = 30, nk = clip.num_bodies();
  NpzArrays a;
  auto make = [&](std::vector<int64_t> shape) {
    NpyArray arr;
    arr.descr = "<f4";
    arr.shape = shape;
    int64_t n = 1;
    for (auto d : shape) n *= d;
    arr.values.assign(static_cast<size_t>(n), 0.0);
    return arr;
  };
  a["fps"] = make({1});
  a["fps"].descr = "<i8";
  a["fps"].values = {50};
  a["joint_pos"] = make({t, nj});
  a["joint_vel"] = make({t, nj});
  for (const char* name : {"body_pos_w", "body_lin_vel_w", "body_ang_vel_w"}) a[name] = make({t, nb, 3});
  a["body_quat_w"] = make({t, nb, 4});
  for (int64_t f = 0; f < t; ++f) {
    for (int64_t k = 0; k < nj; ++k) {
      const auto j = std::find(robot.joint_names().begin(), robot.joint_names().end(), order[k]) -
                     robot.joint_names().begin();
      a["joint_pos"].values[f * nj + k] = clip.joint_pos[f * nj + j];
      a["joint_vel"].values[f * nj + k] = clip.joint_vel[f * nj + j];
      const std::string link = order[k].substr(0, order[k].size() - 6) + "_link";
      const auto kp = std::find(clip.body_names.begin(), clip.body_names.end(), link) - clip.body_names.begin();
      if (kp < nk) {
        for (int i = 0; i < 3; ++i) a["body_pos_w"].values[(f * nb + k + 1) * 3 + i] = clip.body_pos[(f * nk + kp) * 3 + i];
      }
    }
    for (int i = 0; i < 3; ++i) {
      a["body_pos_w"].values[f * nb * 3 + i] = clip.root_pos[f * 3 + i];
      a["body_lin_vel_w"].values[f * nb * 3 + i] = clip.root_lin_vel[f * 3 + i];
      a["body_ang_vel_w"].values[f * nb * 3 + i] = clip.root_ang_vel[f * 3 + i];
    }
    for (int i = 0; i < 4; ++i) a["body_quat_w"].values[f * nb * 4 + i] = clip.root_quat[f * 4 + i];
    for (int64_t b = 1; b < nb; ++b) a["body_quat_w"].values[(f * nb + b) * 4] = 1.0;
  }
  return a;
}

double WorstDifference(const std::vector<double>& a, const std::vector<double>& b) {
  double worst = a.size() == b.size() ? 0 : 1e9;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) worst = std::max(worst, std::abs(a[i] - b[i]));
  return worst;
}

TEST(Npz, AG1FileWithoutNamesIsReadInTheLayoutItsBodiesFit) {
  const auto robot = G1();
  // A walk: every joint moves differently, left from right, and the root turns.
  const Clip clip = GenerateMotion(*robot, SlowWalkSpecs(1, 11)[0]);
  // Isaac Lab's order, derived here (not copied from the reader): G1's
  // kinematic tree breadth first, children in the MJCF's order.
  std::vector<std::string> isaac;
  {
    const mjModel* m = robot->model();
    std::vector<int> queue = {robot->root_body_id()};
    for (size_t i = 0; i < queue.size(); ++i) {
      for (int b = 1; b < m->nbody; ++b) {
        if (m->body_parentid[b] == queue[i] && b != queue[i]) queue.push_back(b);
      }
    }
    for (int b : queue) {
      for (int j = m->body_jntadr[b]; j >= 0 && j < m->body_jntadr[b] + m->body_jntnum[b]; ++j) {
        if (m->jnt_type[j] == mjJNT_HINGE) isaac.push_back(mj_id2name(m, mjOBJ_JOINT, j));
      }
    }
  }
  ASSERT_EQ(isaac.size(), 29u);
  // docs/robots.md's policy order: hip pitch L/R, waist yaw, hip roll L/R, ...
  EXPECT_EQ(isaac[0], "left_hip_pitch_joint");
  EXPECT_EQ(isaac[1], "right_hip_pitch_joint");
  EXPECT_EQ(isaac[2], "waist_yaw_joint");
  EXPECT_EQ(isaac[3], "left_hip_roll_joint");
  EXPECT_EQ(isaac[28], "right_wrist_yaw_joint");
  testing::TempDir dir;
  for (const bool in_isaac_order : {true, false}) {
    SCOPED_TRACE(in_isaac_order ? "Isaac Lab's order" : "the MJCF's order");
    const std::string path = dir.File(in_isaac_order ? "isaac.npz" : "mjcf.npz");
    WriteNpzArrays(path, G1FileWithoutNames(*robot, clip, in_isaac_order ? isaac : robot->joint_names()));
    const Clip back = ReadNpz(path, robot.get());
    EXPECT_EQ(back.joint_names, robot->joint_names());
    // float32 in the file: the joints to its rounding, the keypoints through FK.
    EXPECT_LT(WorstDifference(back.joint_pos, clip.joint_pos), 1e-6);
    EXPECT_LT(WorstDifference(back.joint_vel, clip.joint_vel), 1e-5) << "the file's joint velocities, permuted";
    EXPECT_LT(WorstDifference(back.root_lin_vel, clip.root_lin_vel), 1e-5);
    EXPECT_LT(WorstDifference(back.body_pos, clip.body_pos), 1e-5);
  }
  // Links that fit neither layout: refused, naming what would settle it.
  NpzArrays a = G1FileWithoutNames(*robot, clip, isaac);
  for (size_t i = 0; i < a["body_pos_w"].values.size(); ++i) {
    if ((i / 3) % 30 != 0) a["body_pos_w"].values[i] += 0.5;  // every link, not the pelvis
  }
  const std::string bad = dir.File("bad.npz");
  WriteNpzArrays(bad, a);
  try {
    ReadNpz(bad, robot.get());
    FAIL() << "a file whose bodies fit no layout was read";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("bad.npz: no joint_names or body_names, and the bodies fit neither"), std::string::npos) << what;
    EXPECT_NE(what.find("add 'joint_names' and 'body_names'"), std::string::npos) << what;
  }
}

}  // namespace
}  // namespace heft

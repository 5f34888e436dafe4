#include "heft/motion/motion_library.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion_library.pb.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

std::shared_ptr<const RobotModel> G1() {
  static auto robot = RobotModel::Load(testing::RobotSpec("g1"));
  return robot;
}

using testing::ErrorOf;

void WriteLibrary(const std::string& dir, const std::vector<Clip>& clips, const std::vector<const Clip*>& raws = {}) {
  const auto& robot = *G1();
  MotionLibraryWriter writer(dir, robot.name(), robot.joint_names(), robot.keypoint_names(), 50.0, true);
  for (size_t i = 0; i < clips.size(); ++i) {
    writer.Add(clips[i], i < raws.size() ? raws[i] : nullptr, "test");
  }
  writer.Finish();
}

Clip Named(Clip c, const std::string& name) {
  c.name = name;
  return c;
}

void ExpectNear(const std::vector<double>& a, const std::vector<double>& b, const char* what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (size_t i = 0; i < a.size(); ++i) ASSERT_NEAR(a[i], b[i], 1e-5 * (1.0 + std::abs(b[i]))) << what << "[" << i << "]";
}

// A raw stream for `clean`: its root shifted 0.2 m in x, named "<name>_raw".
Clip ShiftedRaw(const Clip& clean) {
  Clip raw = clean;
  raw.name = clean.name + "_raw";
  for (size_t i = 0; i < raw.root_pos.size(); i += 3) raw.root_pos[i] += 0.2;
  return raw;
}

TEST(MotionLibrary, RoundTripsClipsAndRawStreams) {
  testing::TempDir dir;
  const Clip stand = MakeStandingClip(*G1(), 2.0);
  const Clip sway = MakeSquatSwayClip(*G1(), 3.0);
  const Clip raw = ShiftedRaw(sway);
  WriteLibrary(dir.File("lib"), {stand, sway}, {nullptr, &raw});

  auto lib = MotionLibrary::Open(dir.File("lib"));
  ASSERT_EQ(lib->size(), 2u);
  EXPECT_EQ(lib->robot(), "g1");
  EXPECT_EQ(lib->entry(1).name, "squat_sway");
  EXPECT_TRUE(lib->entry(1).has_raw);
  EXPECT_EQ(lib->Find("standing"), 0);
  EXPECT_EQ(lib->Find("nope"), -1);
  const ReferenceMotion m = lib->Load(1);
  EXPECT_TRUE(m.paired());
  EXPECT_EQ(m.clean->num_frames, sway.num_frames);
  ExpectNear(m.clean->root_pos, sway.root_pos, "root_pos");
  ExpectNear(m.clean->joint_pos, sway.joint_pos, "joint_pos");
  ExpectNear(m.clean->body_quat, sway.body_quat, "body_quat");
  ExpectNear(m.clean->body_lin_vel, sway.body_lin_vel, "body_lin_vel");
  ExpectNear(m.raw->root_pos, raw.root_pos, "raw root_pos");
  EXPECT_EQ(m.clean->foot_contact, sway.foot_contact);
  const ReferenceMotion s = lib->Load(0);
  EXPECT_FALSE(s.paired());  // mocap clip: raw falls back to clean
  EXPECT_EQ(lib->LoadSet()->size(), 2u);
}

TEST(MotionLibrary, ACorruptRecordIsDetectedByItsChecksum) {
  testing::TempDir dir;
  WriteLibrary(dir.File("lib"), {MakeStandingClip(*G1(), 1.0)});
  {
    std::fstream shard(dir.File("lib/shard-00000.bin"), std::ios::in | std::ios::out | std::ios::binary);
    shard.seekp(40);
    shard.put('\x5a');
  }
  auto lib = MotionLibrary::Open(dir.File("lib"));
  const std::string msg = ErrorOf([&] { lib->Load(0); });
  EXPECT_NE(msg.find("checksum"), std::string::npos) << msg;
  EXPECT_NE(msg.find("standing"), std::string::npos) << msg;
}

TEST(MotionLibrary, MissingIndexWrongVersionAndTruncatedShardAreErrors) {
  testing::TempDir dir;
  EXPECT_NE(ErrorOf([&] { MotionLibrary::Open(dir.File("none")); }).find("not a motion library"), std::string::npos);
  WriteLibrary(dir.File("lib"), {MakeStandingClip(*G1(), 1.0)});
  // Truncate the shard.
  std::filesystem::resize_file(dir.File("lib/shard-00000.bin"), 20);
  auto lib = MotionLibrary::Open(dir.File("lib"));
  EXPECT_NE(ErrorOf([&] { lib->Load(0); }).find("truncated"), std::string::npos);
  // Bump the format version.
  library::LibraryIndex index;
  {
    std::ifstream in(dir.File("lib/index.pb"), std::ios::binary);
    ASSERT_TRUE(index.ParseFromIstream(&in));
  }
  index.set_format_version(99);
  {
    std::ofstream out(dir.File("lib/index.pb"), std::ios::binary | std::ios::trunc);
    index.SerializeToOstream(&out);
  }
  const std::string msg = ErrorOf([&] { MotionLibrary::Open(dir.File("lib")); });
  EXPECT_NE(msg.find("format_version: 99"), std::string::npos) << msg;
}

TEST(MotionLibrary, WriterRejectsDuplicatesMismatchedPairsAndExistingLibraries) {
  testing::TempDir dir;
  const auto& robot = *G1();
  {
    MotionLibraryWriter w(dir.File("lib"), "g1", robot.joint_names(), robot.keypoint_names(), 50.0);
    const Clip stand = MakeStandingClip(robot, 1.0);
    w.Add(stand, nullptr, "t");
    EXPECT_NE(ErrorOf([&] { w.Add(stand, nullptr, "t"); }).find("already"), std::string::npos);
    const Clip longer = Named(MakeStandingClip(robot, 2.0), "standing2");
    const Clip shorter = MakeStandingClip(robot, 1.0);
    EXPECT_NE(ErrorOf([&] { w.Add(longer, &shorter, "t"); }).find("sequence length"), std::string::npos);
    w.Finish();
  }
  EXPECT_NE(ErrorOf([&] {
              MotionLibraryWriter w(dir.File("lib"), "g1", robot.joint_names(), robot.keypoint_names(), 50.0);
            }).find("exists already"),
            std::string::npos);
}

TEST(MergeMotionLibraries, CopiesPairsSourcesAndSplitsInOrder) {
  testing::TempDir dir;
  const Clip stand = MakeStandingClip(*G1(), 2.0);
  const Clip sway = MakeSquatSwayClip(*G1(), 3.0);
  const Clip raw = ShiftedRaw(sway);
  WriteLibrary(dir.File("a"), {stand});
  {
    const auto& robot = *G1();
    MotionLibraryWriter w(dir.File("b"), robot.name(), robot.joint_names(), robot.keypoint_names(), 50.0);
    w.Add(sway, &raw, "procedural:sway", "d_random");
    w.Finish();
  }
  const MergeSummary m = MergeMotionLibraries({dir.File("a"), dir.File("b")}, dir.File("merged"), false);
  EXPECT_EQ(m.clips, 2u);
  EXPECT_EQ(m.paired, 1u);
  auto lib = MotionLibrary::Open(dir.File("merged"));
  ASSERT_EQ(lib->size(), 2u);
  EXPECT_EQ(lib->entry(0).name, "standing");
  EXPECT_FALSE(lib->entry(0).has_raw);
  EXPECT_EQ(lib->entry(1).name, "squat_sway");
  EXPECT_EQ(lib->entry(1).source, "procedural:sway");
  EXPECT_EQ(lib->entry(1).split, "d_random");
  MergeMotionLibraries({dir.File("a"), dir.File("b")}, dir.File("relabeled"), false, "train");
  EXPECT_EQ(MotionLibrary::Open(dir.File("relabeled"))->entry(1).split, "train");
  const ReferenceMotion r = lib->Load(1);
  ASSERT_TRUE(r.paired());
  ExpectNear(r.raw->root_pos, raw.root_pos, "raw root_pos");
  ExpectNear(r.clean->root_pos, sway.root_pos, "clean root_pos");
}

TEST(MergeMotionLibraries, RefusesSharedNamesOtherRobotsAndItsOwnInput) {
  testing::TempDir dir;
  WriteLibrary(dir.File("a"), {MakeStandingClip(*G1(), 1.0)});
  WriteLibrary(dir.File("b"), {MakeStandingClip(*G1(), 2.0)});
  const std::string shared = ErrorOf([&] { MergeMotionLibraries({dir.File("a"), dir.File("b")}, dir.File("m"), false); });
  EXPECT_NE(shared.find("clip 'standing' is in both"), std::string::npos) << shared;
  EXPECT_FALSE(std::filesystem::exists(dir.File("m") + "/index.pb")) << "nothing written before the checks";

  auto l7 = RobotModel::Load(testing::RobotSpec("l7"));
  {
    MotionLibraryWriter w(dir.File("l7"), l7->name(), l7->joint_names(), l7->keypoint_names(), 50.0);
    w.Add(MakeStandingClip(*l7, 1.0), nullptr, "t");
    w.Finish();
  }
  const std::string robot = ErrorOf([&] { MergeMotionLibraries({dir.File("a"), dir.File("l7")}, dir.File("m"), false); });
  EXPECT_NE(robot.find("has robot l7"), std::string::npos) << robot;
  const std::string self = ErrorOf([&] { MergeMotionLibraries({dir.File("a")}, dir.File("a"), true); });
  EXPECT_NE(self.find("is also an input"), std::string::npos) << self;
  EXPECT_EQ(MotionLibrary::Open(dir.File("a"))->size(), 1u) << "the input is intact";
  EXPECT_NE(ErrorOf([&] { MergeMotionLibraries({}, dir.File("m"), false); }).find("no input"), std::string::npos);
}

TEST(PairedLoader, RejectsMismatchesNamingTheFirstOne) {
  testing::TempDir dir;
  const auto& robot = *G1();
  const Clip a = MakeStandingClip(robot, 1.0);
  const Clip b = Named(MakeSquatSwayClip(robot, 1.0), "sway");
  WriteLibrary(dir.File("teacher"), {a, b});
  WriteLibrary(dir.File("student"), {a, b});
  EXPECT_EQ(LoadPairedSet(*MotionLibrary::Open(dir.File("teacher")), *MotionLibrary::Open(dir.File("student")))->size(), 2u);

  // Clip count.
  WriteLibrary(dir.File("fewer"), {a});
  std::string msg = ErrorOf([&] {
    LoadPairedSet(*MotionLibrary::Open(dir.File("teacher")), *MotionLibrary::Open(dir.File("fewer")));
  });
  EXPECT_NE(msg.find("motion count differs: 2 teacher clips vs 1 student"), std::string::npos) << msg;

  // Sequence length.
  WriteLibrary(dir.File("longer"), {a, Named(MakeSquatSwayClip(robot, 2.0), "sway")});
  msg = ErrorOf([&] {
    LoadPairedSet(*MotionLibrary::Open(dir.File("teacher")), *MotionLibrary::Open(dir.File("longer")));
  });
  EXPECT_NE(msg.find("paired clip 'sway': sequence length differs"), std::string::npos) << msg;

  // Joint names: rename joint 3 in the student library.
  {
    auto names = robot.joint_names();
    names[3] = "left_knee_renamed";
    Clip a2 = a, b2 = b;
    a2.joint_names = b2.joint_names = names;
    MotionLibraryWriter w(dir.File("renamed"), "g1", names, robot.keypoint_names(), 50.0);
    w.Add(a2, nullptr, "t");
    w.Add(b2, nullptr, "t");
    w.Finish();
  }
  msg = ErrorOf([&] {
    LoadPairedSet(*MotionLibrary::Open(dir.File("teacher")), *MotionLibrary::Open(dir.File("renamed")));
  });
  EXPECT_NE(msg.find("joint_names[3] differs: 'left_knee_joint' vs 'left_knee_renamed'"), std::string::npos) << msg;

  // Body names.
  {
    auto bodies = robot.keypoint_names();
    bodies[0] = "head_renamed";
    Clip a2 = a, b2 = b;
    a2.body_names = b2.body_names = bodies;
    MotionLibraryWriter w(dir.File("bodies"), "g1", robot.joint_names(), bodies, 50.0);
    w.Add(a2, nullptr, "t");
    w.Add(b2, nullptr, "t");
    w.Finish();
  }
  msg = ErrorOf([&] {
    LoadPairedSet(*MotionLibrary::Open(dir.File("teacher")), *MotionLibrary::Open(dir.File("bodies")));
  });
  EXPECT_NE(msg.find("body_names[0] differs: 'head_mimic' vs 'head_renamed'"), std::string::npos) << msg;
}

TEST(PairedStreams, InMemoryPairsAreCheckedToo) {
  const auto& robot = *G1();
  const Clip a = MakeStandingClip(robot, 1.0);
  Clip b = MakeStandingClip(robot, 1.5);
  MotionSet set;
  const std::string msg = ErrorOf([&] { set.AddPair(std::make_shared<Clip>(a), std::make_shared<Clip>(b)); });
  EXPECT_NE(msg.find("sequence length differs"), std::string::npos) << msg;
}

}  // namespace
}  // namespace heft

#include "heft/wpc/caps_file.h"

#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/rl/checkpoint.h"
#include "heft/sim/payload.h"
#include "tests/wpc/wpc_test_util.h"

namespace heft {
namespace {

using testing::ErrorOf;

config::PayloadCapsFile SmallFile() {
  config::PayloadCapsFile file = MakeCapsFileHeader(SearchSettings(), "g1", "runs/expert/teacher_00000100.ckpt");
  auto* walk = file.add_motions();
  walk->set_motion("walk");
  for (double c : {30.0, 0.0, 15.0}) walk->add_cap_kg(c);
  auto* stand = file.add_motions();
  stand->set_motion("standing");
  stand->add_cap_kg(25.0);
  return file;
}

TEST(CapsFile, HeaderRecordsTheSearchSettings) {
  SearchSettings s;
  s.window_s = 4;
  s.ramp_s = 0.5;
  s.grid_kg = ParseLoadGrid("20:0:2.5");
  const auto file = MakeCapsFileHeader(s, "l7", "expert.ckpt");
  EXPECT_EQ(file.format_version(), 1);
  EXPECT_EQ(file.robot(), "l7");
  EXPECT_EQ(file.window_s(), 4.0);
  EXPECT_EQ(file.ramp_s(), 0.5);
  EXPECT_EQ(file.load_grid(), "20:0:2.5");
  EXPECT_EQ(file.expert_checkpoint(), "expert.ckpt");
  const SearchSettings back = CapsFileSettings(file, "f");
  EXPECT_EQ(back.window_s, s.window_s);
  EXPECT_EQ(back.ramp_s, s.ramp_s);
  EXPECT_EQ(back.grid_kg, s.grid_kg);
}

TEST(CapsFile, WrittenFileReadsBackAndLoadsAsTrainingsWindowCaps) {
  testing::TempDir dir;
  const std::string path = dir.File("caps.pb");
  WriteCapsFile(path, SmallFile());
  EXPECT_EQ(ReadCapsFile(path).SerializeAsString(), SmallFile().SerializeAsString());
  // The existing training-side reader accepts it.
  const auto caps = LoadWindowCaps(path, 30.0, 5.0, "g1");
  EXPECT_TRUE(caps->has_labels());
  EXPECT_EQ(caps->CapKg("walk", 0), 30.0);
  EXPECT_EQ(caps->CapKg("walk", 1), 0.0);
  EXPECT_EQ(caps->CapKg("walk", 2), 15.0);
  EXPECT_EQ(caps->CapKg("standing", 0), 25.0);
  EXPECT_EQ(caps->CapKg("walk", 3), 30.0);  // past the labels: the global cap
  // ...and refuses it for another robot or window length.
  EXPECT_NE(ErrorOf([&] { LoadWindowCaps(path, 30.0, 5.0, "l7"); }).find("field robot: 'g1'"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { LoadWindowCaps(path, 30.0, 4.0, "g1"); }).find("field window_s"), std::string::npos);
}

TEST(CapsFile, TrainingRefusesAFileWithoutARobotOrWithAMotionTwiceNamingTheField) {
  testing::TempDir dir;
  const std::string path = dir.File("caps.pb");
  // Written raw: WriteCapsFile would refuse these.
  auto write = [&](const config::PayloadCapsFile& f) { WriteFileAtomically(path, f.SerializeAsString()); };
  config::PayloadCapsFile f = SmallFile();
  f.clear_robot();
  write(f);
  EXPECT_EQ(ErrorOf([&] { LoadWindowCaps(path, 30.0, 5.0, "g1"); }),
            path + ": field robot: empty: expected the robot the caps were labeled on");
  EXPECT_EQ(ErrorOf([&] { LoadWindowCaps(path, 30.0, 5.0, ""); }),
            path + ": field robot: empty: expected the robot the caps were labeled on");
  f = SmallFile();
  f.mutable_motions(1)->set_motion("walk");
  write(f);
  EXPECT_EQ(ErrorOf([&] { LoadWindowCaps(path, 30.0, 5.0, "g1"); }),
            path + ": field motions[1].motion: value 'walk': the motion appears twice (also motions[0])");
  f = SmallFile();
  f.mutable_motions(0)->clear_motion();
  write(f);
  EXPECT_EQ(ErrorOf([&] { LoadWindowCaps(path, 30.0, 5.0, "g1"); }),
            path + ": field motions[0].motion: empty: expected a motion name");
}

TEST(CapsFile, ALabeledFileRoundTripsThroughDisk) {
  auto robot = testing::LoadRobot("g1");
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 6.0)));
  WindowLabeler labeler(testing::TestExpertEnvConfig(), robot, motions, std::make_shared<HoldPoseExpert>(),
                        testing::TestSettings(), LabelerOptions{2, 0, {}});
  const auto file = LabelAllInProcess(labeler, "builtin:hold_pose");
  testing::TempDir dir;
  WriteCapsFile(dir.File("caps.pb"), file);
  const auto back = ReadCapsFile(dir.File("caps.pb"));
  ASSERT_EQ(back.motions_size(), 1);
  ASSERT_EQ(back.motions(0).cap_kg_size(), 2);
  const auto caps = LoadWindowCaps(dir.File("caps.pb"), 30.0, 5.0, "g1");
  for (int w = 0; w < 2; ++w) EXPECT_EQ(caps->CapKg("standing", w), file.motions(0).cap_kg(w));
}

TEST(CapsFile, RejectsInvalidFilesNamingTheField) {
  auto error = [](auto edit) {
    config::PayloadCapsFile f = SmallFile();
    edit(f);
    return ErrorOf([&] { ValidateCapsFile(f, "caps.pb"); });
  };
  using F = config::PayloadCapsFile;
  EXPECT_EQ(error([](F&) {}), "");
  EXPECT_EQ(error([](F& f) { f.set_format_version(2); }), "caps.pb: field format_version: value 2: expected 1");
  EXPECT_EQ(error([](F& f) { f.clear_robot(); }),
            "caps.pb: field robot: empty: expected the robot the caps were labeled on");
  EXPECT_EQ(error([](F& f) { f.clear_expert_checkpoint(); }),
            "caps.pb: field expert_checkpoint: empty: expected the expert that labeled the caps");
  EXPECT_EQ(error([](F& f) { f.set_window_s(0); }), "caps.pb: field window_s: value 0: expected > 0 s");
  EXPECT_EQ(error([](F& f) { f.set_ramp_s(-1); }), "caps.pb: field ramp_s: value -1: expected >= 0 s");
  EXPECT_NE(error([](F& f) { f.set_load_grid("30:0"); }).find("caps.pb: field load_grid: load grid '30:0'"),
            std::string::npos);
  EXPECT_EQ(error([](F& f) { f.mutable_motions(1)->set_motion("walk"); }),
            "caps.pb: field motions[1].motion: value 'walk': the motion appears twice (also motions[0])");
  EXPECT_EQ(error([](F& f) { f.mutable_motions(0)->clear_motion(); }),
            "caps.pb: field motions[0].motion: empty: expected a motion name");
  EXPECT_EQ(error([](F& f) { f.mutable_motions(0)->set_cap_kg(2, 12.5); }),
            "caps.pb: field motions[0].cap_kg[2]: value 12.5 (motion 'walk'): expected 0 or a load of load_grid "
            "'30:0:5'");
  EXPECT_NE(error([](F& f) { f.mutable_motions(0)->set_cap_kg(0, -5); }).find("cap_kg[0]: value -5"),
            std::string::npos);
}

TEST(CapsFile, WritingAnInvalidFileLeavesTheOldOne) {
  testing::TempDir dir;
  const std::string path = dir.File("caps.pb");
  WriteCapsFile(path, SmallFile());
  config::PayloadCapsFile bad = SmallFile();
  bad.set_window_s(-5);
  EXPECT_NE(ErrorOf([&] { WriteCapsFile(path, bad); }).find(path + ": field window_s"), std::string::npos);
  EXPECT_EQ(ReadCapsFile(path).window_s(), 5.0);
}

TEST(CapsFile, ReadingMissingOrCorruptFilesFailsNamingThePath) {
  testing::TempDir dir;
  EXPECT_EQ(ErrorOf([&] { ReadCapsFile(dir.File("none.pb")); }), dir.File("none.pb") + ": cannot open");
  WriteFileAtomically(dir.File("junk.pb"), std::string("\xff\xff\xff\xff not a protobuf", 20));
  EXPECT_EQ(ErrorOf([&] { ReadCapsFile(dir.File("junk.pb")); }),
            dir.File("junk.pb") + ": not a PayloadCapsFile (protobuf parse failed)");
  WriteFileAtomically(dir.File("empty.pb"), "");
  EXPECT_EQ(ErrorOf([&] { ReadCapsFile(dir.File("empty.pb")); }),
            dir.File("empty.pb") + ": field format_version: value 0: expected 1");
}

// Training reads the caps file through payload.caps_file (resolved relative
// to the env config) and samples each window's load under its cap:
// Eq. window_load_sample, F ~ U(0, cap * clip(p / 0.8, 0, 1)).
TEST(CapsFile, TrainingEnvSamplesLoadsUnderEachWindowsCapScaledByProgress) {
  auto robot = testing::LoadRobot("g1");
  testing::TempDir dir;
  config::PayloadCapsFile file = MakeCapsFileHeader(SearchSettings(), "g1", "expert.ckpt");
  auto* mc = file.add_motions();
  mc->set_motion("standing");
  const std::vector<double> caps = {20.0, 0.0, 30.0};
  for (double c : caps) mc->add_cap_kg(c);
  WriteCapsFile(dir.File("caps.pb"), file);
  {
    std::ofstream env(dir.File("env.textproto"));
    env << "robot: \"" << testing::RobotSpec("g1") << "\"\n"
        << "num_envs: 8\nnum_threads: 2\ninitial_progress: 0.4\n"
        << "pd { gain_set: STANDBY }\n"
        << "payload { caps_file: \"caps.pb\" }\n";
  }
  const config::EnvConfig c = LoadEnvConfig(dir.File("env.textproto"));
  ASSERT_EQ(c.payload().caps_file(), dir.File("caps.pb"));
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 15.0)));
  VectorEnv env(c, robot, motions);
  ASSERT_TRUE(env.shared().caps->has_labels());
  env.Reset();
  std::vector<float> actions(static_cast<size_t>(env.num_envs()) * env.num_joints(), 0.0f);
  const double scale = 0.5;  // clip(0.4 / 0.8, 0, 1)
  std::vector<double> max_load(3, 0.0);
  std::vector<int> seen(3, 0);
  for (int step = 0; step < 800; ++step) {
    for (int i = 0; i < env.num_envs(); ++i) {
      const PayloadModel& p = env.env(i).payload();
      const int w = p.window();
      ASSERT_EQ(w, static_cast<int>(std::floor(p.clip_time_s() / 5.0)));
      ASSERT_GE(w, 0);
      ASSERT_LT(w, 3);
      ASSERT_EQ(p.cap_kg(), caps[w]);
      ASSERT_GE(p.target_load_kg(), 0.0);
      ASSERT_LE(p.target_load_kg(), caps[w] * scale) << "window " << w;
      max_load[w] = std::max(max_load[w], p.target_load_kg());
      ++seen[w];
    }
    env.Step(actions.data());
  }
  for (int w = 0; w < 3; ++w) ASSERT_GT(seen[w], 0) << "window " << w << " never sampled";
  // Loads fill their range: near the scaled cap, and none where the cap is 0.
  EXPECT_GT(max_load[0], 0.5 * caps[0] * scale);
  EXPECT_EQ(max_load[1], 0.0);
  EXPECT_GT(max_load[2], 0.5 * caps[2] * scale);
}

}  // namespace
}  // namespace heft

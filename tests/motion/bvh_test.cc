// BVH parsing and import: hand-computed forward kinematics with unusual
// channel orders, axis and unit conversion, resampling, error messages, and
// the real CMU file 131_01.bvh.
#include "heft/motion/bvh.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/common/paths.h"

namespace heft {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// Root with the rotation channels first in Y X Z order and the positions
// last; a child with Z X Y rotations; an End Site 5 units up the child.
constexpr char kTwoJoints[] = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Yrotation Xrotation Zrotation Xposition Yposition Zposition
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 90 1 2 3 0 0 0
90 90 0 0 0 0 0 90 0
)";

Vec3 Pos(const HumanMotion& m, int frame, const char* joint) {
  const int j = m.JointIndex(joint);
  EXPECT_GE(j, 0) << joint;
  return Vec3From(m.Position(frame, std::max(j, 0)));
}

void ExpectNear(const Vec3& actual, const Vec3& expected, double tol = 1e-9) {
  EXPECT_LT((actual - expected).norm(), tol) << "actual " << actual.transpose() << " expected "
                                             << expected.transpose();
}

// Runs `body` and returns the heft::Error message it throws ("" if none).
template <typename F>
std::string ErrorOf(F body) {
  try {
    body();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

std::string CmuPath() { return SourceDir() + "/data/mocap/cmu/131_01.bvh"; }

TEST(Bvh, ParsesJointsChannelsAndEndSitesInFileOrder) {
  const BvhMotion bvh = ParseBvh(kTwoJoints, "two.bvh");
  ASSERT_EQ(bvh.joints.size(), 3u);
  EXPECT_EQ(bvh.joints[0].name, "Hips");
  EXPECT_EQ(bvh.joints[1].name, "Chest");
  EXPECT_EQ(bvh.joints[2].name, "Chest_end");
  EXPECT_EQ(bvh.joints[1].parent, 0);
  EXPECT_EQ(bvh.joints[2].parent, 1);
  EXPECT_TRUE(bvh.joints[2].end_site);
  EXPECT_EQ(bvh.joints[0].channels.front(), BvhChannel::kYrotation);
  EXPECT_EQ(bvh.joints[0].channels.back(), BvhChannel::kZposition);
  EXPECT_EQ(bvh.joints[1].first_channel, 6);
  EXPECT_EQ(bvh.num_channels, 9);
  EXPECT_EQ(bvh.num_frames, 2);
  EXPECT_DOUBLE_EQ(bvh.frame_time_s, 0.5);
  EXPECT_DOUBLE_EQ(bvh.values[9 + 1], 90.0);  // frame 1, root Xrotation
}

TEST(Bvh, ForwardKinematicsAppliesRotationsInListedOrderThenMapsYUpToZUp) {
  BvhImportOptions options;
  options.unit_scale_m = 0.01;
  options.target_fps = 0;  // keep 2 Hz
  const HumanMotion m = BvhToHumanMotion(ParseBvh(kTwoJoints, "two.bvh"), options);
  ASSERT_EQ(m.num_frames, 2);
  ASSERT_EQ(m.num_joints(), 3);
  EXPECT_DOUBLE_EQ(m.fps, 2.0);
  EXPECT_EQ(m.name, "two");
  // Frame 0, file frame: root at (1, 2, 3) rotated Rz(90); the chest offset
  // (0, 10, 0) becomes (-10, 0, 0): chest (-9, 2, 3), end (-14, 2, 3).
  // heft = 0.01 * (z, x, y)_file.
  ExpectNear(Pos(m, 0, "Hips"), Vec3(0.03, 0.01, 0.02));
  ExpectNear(Pos(m, 0, "Chest"), Vec3(0.03, -0.09, 0.02));
  ExpectNear(Pos(m, 0, "Chest_end"), Vec3(0.03, -0.14, 0.02));
  // Rz(90) about the file's z (= heft x): quaternion (cos 45, sin 45, 0, 0).
  const Quat root0 = QuatFromWxyz(m.Rotation(0, 0));
  EXPECT_NEAR(std::abs(root0.dot(Quat(std::cos(45 * kDeg), std::sin(45 * kDeg), 0, 0))), 1.0, 1e-12);
  // Frame 1: root R = Ry(90) Rx(90) (listed order). Rx(90) takes the offset
  // (0, 10, 0) to (0, 0, 10) and Ry(90) takes that to (10, 0, 0). (The
  // other order, Rx Ry, would give (0, 0, 10).) The chest's Xrotation 90
  // takes the End Site (0, 5, 0) to (0, 0, 5) in the chest frame, and the
  // root to (0, -5, 0): end (10, -5, 0).
  ExpectNear(Pos(m, 1, "Hips"), Vec3(0, 0, 0));
  ExpectNear(Pos(m, 1, "Chest"), Vec3(0, 0.10, 0));
  ExpectNear(Pos(m, 1, "Chest_end"), Vec3(0, 0.10, -0.05));
}

TEST(Bvh, ZUpFilesKeepTheirAxes) {
  BvhImportOptions options;
  options.unit_scale_m = 1.0;
  options.y_up = false;
  options.target_fps = 0;
  const HumanMotion m = BvhToHumanMotion(ParseBvh(kTwoJoints, "two.bvh"), options);
  ExpectNear(Pos(m, 0, "Chest_end"), Vec3(-14, 2, 3));
  ExpectNear(Pos(m, 1, "Chest_end"), Vec3(10, -5, 0));
}

TEST(Bvh, GuessedUnitScaleMakesTheRestPose1Point7MetresTall) {
  // Rest pose: root at 0, End Site 15 units up; frame 0 of this file is the
  // rest pose translated by (1, 2, 3) units.
  constexpr char kRest[] = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 3 Xposition Yposition Zposition
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 1 Zrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.02
1 2 3 0
)";
  const HumanMotion m = BvhToHumanMotion(ParseBvh(kRest, "rest.bvh"), BvhImportOptions{});
  const double s = 1.7 / 15.0;
  ExpectNear(Pos(m, 0, "Hips"), s * Vec3(3, 1, 2));
  ExpectNear(Pos(m, 0, "Chest_end"), s * Vec3(3, 1, 17));
  EXPECT_NEAR(Pos(m, 0, "Chest_end").z() - Pos(m, 0, "Hips").z(), 1.7, 1e-12);
}

TEST(Bvh, ResamplesFrom120To50HzWithLinearPositionsAndSlerpedRotations) {
  // 13 frames at 120 Hz (0.1 s): root x = 1.2 i units, root z rotation
  // 10 i degrees. At 50 Hz: floor(0.1 * 50) + 1 = 6 frames, frame k at
  // source index 2.4 k.
  std::string text = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 4 Xposition Yposition Zposition Zrotation
  End Site
  {
    OFFSET 0 1 0
  }
}
MOTION
Frames: 13
Frame Time: .0083333
)";
  for (int i = 0; i < 13; ++i) text += fmt::format("{} 0 0 {}\n", 1.2 * i, 10 * i);
  BvhImportOptions options;
  options.unit_scale_m = 1.0;
  options.y_up = false;
  const HumanMotion m = BvhToHumanMotion(ParseBvh(text, "walk.bvh"), options);
  ASSERT_EQ(m.num_frames, 6);
  EXPECT_DOUBLE_EQ(m.fps, 50.0);
  // k = 1: index 2.4 -> x = 2.88, angle 24 deg; the End Site (0, 1, 0)
  // rotated by 24 deg about z: (-sin 24, cos 24, 0).
  ExpectNear(Pos(m, 1, "Hips"), Vec3(2.88, 0, 0));
  ExpectNear(Pos(m, 1, "Hips_end"), Vec3(2.88 - std::sin(24 * kDeg), std::cos(24 * kDeg), 0));
  const Quat q1 = QuatFromWxyz(m.Rotation(1, 0));
  EXPECT_NEAR(q1.angularDistance(Quat(Eigen::AngleAxisd(24 * kDeg, Vec3::UnitZ()))), 0.0, 1e-9);
  // k = 5 is the last source frame exactly (index 12).
  ExpectNear(Pos(m, 5, "Hips"), Vec3(14.4, 0, 0));
}

TEST(Bvh, TruncatedHierarchyNamesTheLineAndTheUnclosedJoint) {
  const std::string text(kTwoJoints);
  // Cut after the End Site: Chest and Hips are never closed.
  const std::string cut = text.substr(0, text.find("  }\n}\nMOTION"));
  const std::string message = ErrorOf([&] { ParseBvh(cut, "cut.bvh"); });
  EXPECT_NE(message.find("cut.bvh:13:"), std::string::npos) << message;
  EXPECT_NE(message.find("missing '}' closing joint 'Chest'"), std::string::npos) << message;
}

TEST(Bvh, MissingMotionSectionIsAnError) {
  const std::string text(kTwoJoints);
  const std::string cut = text.substr(0, text.find("MOTION"));
  const std::string message = ErrorOf([&] { ParseBvh(cut, "nomotion.bvh"); });
  EXPECT_NE(message.find("nomotion.bvh:15:"), std::string::npos) << message;
  EXPECT_NE(message.find("expected 'MOTION'"), std::string::npos) << message;
}

TEST(Bvh, FewerFramesThanDeclaredIsAnError) {
  std::string text(kTwoJoints);
  text.replace(text.find("Frames: 2"), 9, "Frames: 3");
  const std::string message = ErrorOf([&] { ParseBvh(text, "short.bvh"); });
  EXPECT_NE(message.find("short.bvh:20:"), std::string::npos) << message;
  EXPECT_NE(message.find("2 of the 3 frames declared by 'Frames:' at line 17"), std::string::npos) << message;
}

TEST(Bvh, UnknownChannelNameIsNamedWithItsLine) {
  std::string text(kTwoJoints);
  text.replace(text.find("Zrotation Xrotation Yrotation"), 9, "Wrotation");
  const std::string message = ErrorOf([&] { ParseBvh(text, "w.bvh"); });
  EXPECT_NE(message.find("w.bvh:9:"), std::string::npos) << message;
  EXPECT_NE(message.find("unknown channel name 'Wrotation' in joint 'Chest'"), std::string::npos) << message;
}

TEST(Bvh, WrongValueCountPerFrameNamesTheLineAndTheCounts) {
  std::string text(kTwoJoints);
  text.replace(text.find("90 90 0 0 0 0 0 90 0"), 20, "90 90 0 0 0 0 0 90");
  const std::string message = ErrorOf([&] { ParseBvh(text, "count.bvh"); });
  EXPECT_NE(message.find("count.bvh:20:"), std::string::npos) << message;
  EXPECT_NE(message.find("frame 1 has 8 values, expected 9"), std::string::npos) << message;
}

TEST(Bvh, BadNumbersAreNamed) {
  std::string text(kTwoJoints);
  text.replace(text.find("1 2 3 0 0 0"), 1, "1.2.3");
  std::string message = ErrorOf([&] { ParseBvh(text, "num.bvh"); });
  EXPECT_NE(message.find("num.bvh:19: bad number '1.2.3'"), std::string::npos) << message;
  text = kTwoJoints;
  text.replace(text.find("OFFSET 0 10 0"), 13, "OFFSET 0 ten 0");
  message = ErrorOf([&] { ParseBvh(text, "off.bvh"); });
  EXPECT_NE(message.find("off.bvh:8: bad number 'ten' (OFFSET of joint 'Chest')"), std::string::npos) << message;
}

TEST(Bvh, MissingFileErrorNamesThePath) {
  const std::string message = ErrorOf([] { LoadBvhFile("/nonexistent/dir/walk.bvh"); });
  EXPECT_NE(message.find("/nonexistent/dir/walk.bvh"), std::string::npos) << message;
}

TEST(BvhCmu, Imports131_01At50HzStandingAbout1Point8MetresFacingPlusX) {
  if (!std::filesystem::exists(CmuPath())) GTEST_SKIP() << "CMU sample not found at " << CmuPath();
  const BvhMotion bvh = LoadBvhFile(CmuPath());
  // 31 joints with channels (root 6, others 3) + 7 End Sites.
  EXPECT_EQ(bvh.joints.size(), 38u);
  EXPECT_EQ(bvh.num_channels, 6 + 30 * 3);
  EXPECT_EQ(bvh.num_frames, 994);
  const HumanMotion m = BvhToHumanMotion(bvh, BvhImportOptions{});
  // 993 / 120 s = 8.275 s -> floor(8.275 * 50) + 1 = 414 frames.
  EXPECT_EQ(m.num_frames, 414);
  EXPECT_DOUBLE_EQ(m.fps, 50.0);
  EXPECT_EQ(m.name, "131_01");

  // Standing at frame 0: head End Site to lowest foot joint 1.6-1.9 m.
  // Over the clip the lowest foot joint stays within 5 cm below and 12 cm
  // above z = 0: these are joint centres, not skin (ankles ride ~10 cm up,
  // the toe End Sites dip up to 3 cm below the floor on tiptoe).
  const char* feet[] = {"LeftAnkle", "LeftToe", "LeftToe_end", "RightAnkle", "RightToe", "RightToe_end"};
  double lowest0 = 1e9;
  for (const char* f : feet) lowest0 = std::min(lowest0, Pos(m, 0, f).z());
  const double height = Pos(m, 0, "Head_end").z() - lowest0;
  EXPECT_GT(height, 1.6);
  EXPECT_LT(height, 1.9);
  for (int f = 0; f < m.num_frames; ++f) {
    double lowest = 1e9;
    for (const char* foot : feet) lowest = std::min(lowest, Pos(m, f, foot).z());
    EXPECT_GT(lowest, -0.05) << "frame " << f;
    EXPECT_LT(lowest, 0.12) << "frame " << f;
  }

  // Facing: in the root's frame the toes are ahead of the ankles (+x) and
  // the left hip is on the left (+y); the subject walks forward (+x).
  const Quat root0 = QuatFromWxyz(m.Rotation(0, m.JointIndex("Hips")));
  const Vec3 toe_fwd = root0.conjugate() * (Pos(m, 0, "LeftToe") - Pos(m, 0, "LeftAnkle"));
  const Vec3 hip_left = root0.conjugate() * (Pos(m, 0, "LeftHip") - Pos(m, 0, "RightHip"));
  EXPECT_GT(toe_fwd.x(), 0.08);
  EXPECT_GT(hip_left.y(), 0.1);
  EXPECT_GT(Pos(m, m.num_frames - 1, "Hips").x() - Pos(m, 0, "Hips").x(), 2.0);

  // With CMU's own units (1/0.45 inch) the hips stand 0.95 m high.
  BvhImportOptions cmu;
  cmu.unit_scale_m = kCmuUnitScaleM;
  const HumanMotion metric = BvhToHumanMotion(bvh, cmu);
  EXPECT_NEAR(Pos(metric, 0, "Hips").z(), 16.9002 * kCmuUnitScaleM, 1e-9);
}

// A skeleton whose rest pose lies flat (every bone along the file's x, so
// no height along y at all), stood up by its first frame's rotations, in
// centimetres: the unit guess takes the first frame's height.
TEST(BvhImport, AUnitGuessFromTheFirstFrameWhenTheRestPoseIsNotUpright) {
  const std::string text =
      "HIERARCHY\r\nROOT Hips\r\n{\r\n  OFFSET 0 0 0\r\n"
      "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n"
      "  JOINT LeftUpLeg\r\n  {\r\n    OFFSET 0 0 0\r\n    CHANNELS 3 Zrotation Xrotation Yrotation\r\n"
      "    JOINT LeftLeg\r\n    {\r\n      OFFSET 45 0 0\r\n      CHANNELS 3 Zrotation Xrotation Yrotation\r\n"
      "      End Site\r\n      {\r\n        OFFSET 45 0 0\r\n      }\r\n    }\r\n  }\r\n"
      "  JOINT Spine\r\n  {\r\n    OFFSET 0 0 0\r\n    CHANNELS 3 Zrotation Xrotation Yrotation\r\n"
      "    End Site\r\n    {\r\n      OFFSET 80 0 0\r\n    }\r\n  }\r\n}\r\n"
      "MOTION\r\nFrames: 2\r\nFrame Time: 0.0333333\r\n"
      // Frame 0: the leg turned -90 deg about z (pointing down), the spine +90 (up).
      "0 90 0 0 0 0 -90 0 0 0 0 0 90 0 0\r\n"
      "0 90 0 0 0 0 -90 0 0 0 0 0 90 0 0\r\n";
  const BvhMotion bvh = ParseBvh(text, "lying_rest.bvh");
  const HumanMotion m = BvhToHumanMotion(bvh, {});
  // 90 cm of leg and 80 of spine: 170 units stand 1.7 m, 0.01 m per unit.
  double lo = 1e9, hi = -1e9;
  for (int j = 0; j < m.num_joints(); ++j) {
    lo = std::min(lo, m.Position(0, j)[2]);
    hi = std::max(hi, m.Position(0, j)[2]);
  }
  EXPECT_NEAR(hi - lo, 1.7, 1e-6);
  // The old guess (rest pose only) had no height to go on at all; with
  // a given unit the import does not guess.
  BvhImportOptions cm;
  cm.unit_scale_m = 0.01;
  const HumanMotion given = BvhToHumanMotion(bvh, cm);
  EXPECT_NEAR(given.Position(0, 0)[2], m.Position(0, 0)[2], 1e-9);
}

// A root's position channels give its position; its OFFSET (LaFAN1 and
// MotionBuilder write the first frame's position there) is not added to
// them. A child's OFFSET still is.
TEST(Bvh, ARootsPositionChannelsReplaceItsOffset) {
  const std::string text =
      "HIERARCHY\nROOT Hips\n{\n  OFFSET 50 60 70\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation "
      "Xrotation\n  JOINT Spine\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Yrotation Xrotation\n    End Site\n"
      "    {\n      OFFSET 0 5 0\n    }\n  }\n}\nMOTION\nFrames: 1\nFrame Time: 0.02\n1 2 3 0 0 0 0 0 0\n";
  BvhImportOptions o;
  o.unit_scale_m = 1.0;
  o.y_up = false;
  o.target_fps = 0;
  const HumanMotion m = BvhToHumanMotion(ParseBvh(text, "root.bvh"), o);
  const double* hips = m.Position(0, m.JointIndex("Hips"));
  const double* spine = m.Position(0, m.JointIndex("Spine"));
  EXPECT_DOUBLE_EQ(hips[0], 1);
  EXPECT_DOUBLE_EQ(hips[1], 2);
  EXPECT_DOUBLE_EQ(hips[2], 3);
  EXPECT_DOUBLE_EQ(spine[1], 12);
}

}  // namespace
}  // namespace heft

#include "heft/motion/csv_import.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <memory>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::shared_ptr<const RobotModel> G1() {
  static std::shared_ptr<const RobotModel> robot = RobotModel::Load(testing::RobotSpec("g1"));
  return robot;
}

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

// A row: position, orientation values, then joint j = base + step * j.
std::string Row(const std::vector<double>& root, double base, double step, int joints = 29) {
  std::string s;
  for (double v : root) s += fmt::format("{},", v);
  for (int j = 0; j < joints; ++j) s += fmt::format("{}{}", base + step * j, j + 1 < joints ? "," : "");
  return s + "\n";
}

std::string WriteFile(const testing::TempDir& dir, const std::string& name, const std::string& text) {
  const std::string path = dir.File(name);
  std::ofstream(path) << text;
  return path;
}

TEST(CsvImport, ReadsRootAndJointsInXyzwOrder) {
  const auto robot = G1();
  testing::TempDir dir;
  // Second row: 90 degree yaw as x y z w = (0, 0, sin 45, cos 45).
  const double h = std::sqrt(0.5);
  const std::string path = WriteFile(dir, "walk.csv",
                                     "root_x,root_y,...\n" + Row({1.0, 2.0, 0.8, 0, 0, 0, 1}, 0.0, 0.01) +
                                         Row({1.5, 2.0, 0.79, 0, 0, h, h}, 0.1, 0.0));
  config::CsvImportConfig cfg;
  cfg.set_header_lines(1);
  const Clip clip = ImportUnitreeCsv(path, *robot, cfg);
  EXPECT_EQ(clip.name, "walk");
  EXPECT_EQ(clip.fps, 30.0);
  ASSERT_EQ(clip.num_frames, 2);
  EXPECT_EQ(clip.root_pos, (std::vector<double>{1.0, 2.0, 0.8, 1.5, 2.0, 0.79}));
  EXPECT_NEAR(clip.root_quat[0], 1.0, 1e-15);
  EXPECT_NEAR(clip.root_quat[4], h, 1e-15);
  EXPECT_NEAR(clip.root_quat[7], h, 1e-15);
  EXPECT_NEAR(clip.joint_pos[17], 0.17, 1e-15);
  EXPECT_NEAR(clip.joint_pos[29 + 17], 0.1, 1e-15);
  // Completed: root velocity from the two frames (30 fps).
  EXPECT_NEAR(clip.root_lin_vel[0], 0.5 * 30.0, 1e-9);
  EXPECT_NEAR(clip.root_ang_vel[2], kPi / 2 * 30.0, 1e-9);
  EXPECT_NO_THROW(clip.Validate());
}

TEST(CsvImport, ConvertsDegreesLengthScaleAndEulerYaw) {
  const auto robot = G1();
  testing::TempDir dir;
  // Millimetres, degrees, Euler roll pitch yaw = (0, 0, 90).
  const std::string path = WriteFile(dir, "deg.csv", Row({100.0, -200.0, 750.0, 0.0, 0.0, 90.0}, 0.0, 1.0));
  config::CsvImportConfig cfg;
  cfg.set_orientation(config::CsvImportConfig::EULER_XYZ);
  cfg.set_degrees(true);
  cfg.set_length_scale(0.001);
  cfg.set_fps(50.0);
  const Clip clip = ImportUnitreeCsv(path, *robot, cfg);
  ASSERT_EQ(clip.num_frames, 1);
  EXPECT_NEAR(clip.root_pos[0], 0.1, 1e-15);
  EXPECT_NEAR(clip.root_pos[1], -0.2, 1e-15);
  EXPECT_NEAR(clip.root_pos[2], 0.75, 1e-15);
  const double h = std::sqrt(0.5);
  EXPECT_NEAR(clip.root_quat[0], h, 1e-15);
  EXPECT_NEAR(clip.root_quat[1], 0.0, 1e-15);
  EXPECT_NEAR(clip.root_quat[2], 0.0, 1e-15);
  EXPECT_NEAR(clip.root_quat[3], h, 1e-15);
  EXPECT_NEAR(clip.joint_pos[0], 0.0, 1e-15);
  EXPECT_NEAR(clip.joint_pos[3], 3.0 * kPi / 180.0, 1e-15);

  // Euler order: roll then pitch, extrinsic: R = Ry(90) Rx(90) maps x to -z
  // and y to x.
  const std::string path2 = WriteFile(dir, "rp.csv", Row({0, 0, 0.7, 90.0, 90.0, 0.0}, 0.0, 0.0));
  const Clip c2 = ImportUnitreeCsv(path2, *robot, cfg);
  const Vec3 x = QuatFromWxyz(&c2.root_quat[0]) * Vec3::UnitX();
  EXPECT_NEAR(x.z(), -1.0, 1e-12);
  const Vec3 y = QuatFromWxyz(&c2.root_quat[0]) * Vec3::UnitY();
  EXPECT_NEAR(y.x(), 1.0, 1e-12);
}

TEST(CsvImport, ReadsWxyzQuaternions) {
  const auto robot = G1();
  testing::TempDir dir;
  // Unnormalized (2, 0, 0, 0) is normalized to identity.
  const std::string path = WriteFile(dir, "wxyz.csv", Row({0, 0, 0.7, 2.0, 0, 0, 0}, 0.0, 0.0));
  config::CsvImportConfig cfg;
  cfg.set_orientation(config::CsvImportConfig::QUAT_WXYZ);
  const Clip clip = ImportUnitreeCsv(path, *robot, cfg);
  EXPECT_EQ(clip.root_quat, (std::vector<double>{1, 0, 0, 0}));
}

TEST(CsvImport, WrongColumnCountNamesPathAndLine) {
  const auto robot = G1();
  testing::TempDir dir;
  const std::string path = WriteFile(dir, "short.csv",
                                     Row({0, 0, 0.7, 0, 0, 0, 1}, 0.0, 0.0) + Row({0, 0, 0.7, 0, 0, 0, 1}, 0.0, 0.0, 28));
  const std::string msg = ErrorOf([&] { ImportUnitreeCsv(path, *robot, {}); });
  EXPECT_NE(msg.find(path + ":2: expected 36 columns, got 35"), std::string::npos) << msg;
}

TEST(CsvImport, NonNumberNamesLineAndColumn) {
  const auto robot = G1();
  testing::TempDir dir;
  std::string row = Row({0, 0, 0.7, 0, 0, 0, 1}, 0.0, 0.0);
  row.replace(row.find(",0,0,0,0"), 8, ",0,0,abc,0");  // column 10: the third joint
  const std::string path = WriteFile(dir, "bad.csv", "header\n" + row);
  config::CsvImportConfig cfg;
  cfg.set_header_lines(1);
  const std::string msg = ErrorOf([&] { ImportUnitreeCsv(path, *robot, cfg); });
  EXPECT_NE(msg.find(path + ":2: column 10 (joint left_hip_yaw_joint): 'abc' is not a number"), std::string::npos)
      << msg;

  const std::string empty = WriteFile(dir, "empty.csv", "header only\n");
  EXPECT_NE(ErrorOf([&] { ImportUnitreeCsv(empty, *robot, cfg); }).find("no data rows"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { ImportUnitreeCsv(dir.File("missing.csv"), *robot, cfg); }).find("cannot open"),
            std::string::npos);
}

TEST(CsvImport, ResamplesLinearlyAndSlerpsRoot) {
  const auto robot = G1();
  testing::TempDir dir;
  // Three frames at 2 fps (1 s): x 0 -> 1 -> 2, yaw 0 -> 90 -> 180 degrees,
  // joints 0 -> 0.2 -> 0.4.
  const std::string path = WriteFile(dir, "slow.csv",
                                     Row({0, 0, 0.7, 0, 0, 0}, 0.0, 0.0) + Row({1, 0, 0.7, 0, 0, 90}, 0.2, 0.0) +
                                         Row({2, 0, 0.7, 0, 0, 180}, 0.4, 0.0));
  config::CsvImportConfig cfg;
  cfg.set_orientation(config::CsvImportConfig::EULER_XYZ);
  cfg.set_degrees(true);
  cfg.set_fps(2.0);
  // Joint angles are in degrees too: 0.2 degrees per source frame.
  const Clip slow = ImportUnitreeCsv(path, *robot, cfg);
  const Clip fast = ResampleClip(*robot, slow, 8.0);
  ASSERT_EQ(fast.num_frames, 9);
  EXPECT_EQ(fast.fps, 8.0);
  for (int k = 0; k < 9; ++k) {
    EXPECT_NEAR(fast.root_pos[3 * k], k / 4.0, 1e-12) << k;
    const double yaw = Yaw(QuatFromWxyz(&fast.root_quat[4 * k]));
    EXPECT_NEAR(std::remainder(yaw - k * kPi / 8.0, 2 * kPi), 0.0, 1e-9) << k;
    EXPECT_NEAR(fast.joint_pos[k * 29 + 5], k * 0.05 * kPi / 180.0, 1e-12) << k;
  }
  EXPECT_THROW(ResampleClip(*robot, slow, 0.0), Error);
}

}  // namespace
}  // namespace heft

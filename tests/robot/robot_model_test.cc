#include "heft/robot/robot_model.h"

#include <cmath>
#include <fstream>
#include <regex>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/text_proto.h"
#include "heft/robot/pd_controller.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

struct JointFact {
  const char* name;
  double lower, upper, torque;
};

// shared/robots/G1.md §2 (ranges; wrists as the URDF's unrounded values)
// and §4 / HEFT rev 1.0 (torque limits), MJCF actuator order.
const JointFact kG1[] = {
    {"left_hip_pitch_joint", -2.5307, 2.8798, 88},   {"left_hip_roll_joint", -0.5236, 2.9671, 139},
    {"left_hip_yaw_joint", -2.7576, 2.7576, 88},     {"left_knee_joint", -0.087267, 2.8798, 139},
    {"left_ankle_pitch_joint", -0.87267, 0.5236, 50}, {"left_ankle_roll_joint", -0.2618, 0.2618, 50},
    {"right_hip_pitch_joint", -2.5307, 2.8798, 88},  {"right_hip_roll_joint", -2.9671, 0.5236, 139},
    {"right_hip_yaw_joint", -2.7576, 2.7576, 88},    {"right_knee_joint", -0.087267, 2.8798, 139},
    {"right_ankle_pitch_joint", -0.87267, 0.5236, 50}, {"right_ankle_roll_joint", -0.2618, 0.2618, 50},
    {"waist_yaw_joint", -2.618, 2.618, 88},          {"waist_roll_joint", -0.52, 0.52, 50},
    {"waist_pitch_joint", -0.52, 0.52, 50},
    {"left_shoulder_pitch_joint", -3.0892, 2.6704, 25}, {"left_shoulder_roll_joint", -1.5882, 2.2515, 25},
    {"left_shoulder_yaw_joint", -2.618, 2.618, 25},  {"left_elbow_joint", -1.0472, 2.0944, 25},
    {"left_wrist_roll_joint", -1.97222, 1.97222, 25}, {"left_wrist_pitch_joint", -1.61443, 1.61443, 5},
    {"left_wrist_yaw_joint", -1.61443, 1.61443, 5},
    {"right_shoulder_pitch_joint", -3.0892, 2.6704, 25}, {"right_shoulder_roll_joint", -2.2515, 1.5882, 25},
    {"right_shoulder_yaw_joint", -2.618, 2.618, 25}, {"right_elbow_joint", -1.0472, 2.0944, 25},
    {"right_wrist_roll_joint", -1.97222, 1.97222, 25}, {"right_wrist_pitch_joint", -1.61443, 1.61443, 5},
    {"right_wrist_yaw_joint", -1.61443, 1.61443, 5},
};

// shared/robots/L7.md §1 and §3, MJCF actuator order (= HEFT policy order).
const JointFact kL7[] = {
    {"left_hip_roll_joint", -0.17, 1.21, 255},     {"left_hip_yaw_joint", -0.52, 1.03, 100},
    {"left_hip_pitch_joint", -1.48, 2.25, 350},    {"left_knee_joint", -1.0, 1.05, 350},
    {"left_ankle_pitch_joint", -0.66, 1.22, 50},   {"left_ankle_roll_joint", -0.31, 0.31, 50},
    {"right_hip_roll_joint", -1.21, 0.17, 255},    {"right_hip_yaw_joint", -1.03, 0.52, 100},
    {"right_hip_pitch_joint", -1.48, 2.25, 350},   {"right_knee_joint", -1.0, 1.05, 350},
    {"right_ankle_pitch_joint", -0.66, 1.22, 50},  {"right_ankle_roll_joint", -0.31, 0.31, 50},
    {"waist_yaw_joint", -1.57, 1.57, 110},         {"waist_roll_joint", -0.26, 0.26, 110},
    {"waist_pitch_joint", -0.09, 1.22, 110},
    {"left_shoulder_pitch_joint", -2.79, 2.79, 95}, {"left_shoulder_roll_joint", -0.56, 2.53, 95},
    {"left_arm_yaw_joint", -4.36, 1.22, 95},       {"left_elbow_pitch_joint", -2.36, 0.7, 95},
    {"left_elbow_yaw_joint", -2.79, 2.79, 35},     {"left_wrist_pitch_joint", -0.79, 0.79, 35},
    {"left_wrist_roll_joint", -1.57, 1.57, 35},
    {"right_shoulder_pitch_joint", -2.79, 2.79, 95}, {"right_shoulder_roll_joint", -2.53, 0.56, 95},
    {"right_arm_yaw_joint", -1.22, 4.36, 95},      {"right_elbow_pitch_joint", -2.36, 0.7, 95},
    {"right_elbow_yaw_joint", -2.79, 2.79, 35},    {"right_wrist_pitch_joint", -0.79, 0.79, 35},
    {"right_wrist_roll_joint", -1.57, 1.57, 35},
};

void ExpectJointsMatchFacts(const RobotModel& robot, const JointFact* facts, int n) {
  ASSERT_EQ(robot.num_joints(), n);
  for (int j = 0; j < n; ++j) {
    EXPECT_EQ(robot.joint_names()[j], facts[j].name) << "joint " << j;
    EXPECT_NEAR(robot.joint_lower()[j], facts[j].lower, 1e-5) << facts[j].name;
    EXPECT_NEAR(robot.joint_upper()[j], facts[j].upper, 1e-5) << facts[j].name;
    EXPECT_DOUBLE_EQ(robot.torque_limit()[j], facts[j].torque) << facts[j].name;
    const int a = robot.actuator_ids()[j];
    EXPECT_DOUBLE_EQ(robot.model()->actuator_ctrlrange[2 * a + 1], facts[j].torque) << facts[j].name;
  }
}

TEST(RobotModel, G1HasTheFactsSheetJointsRangesAndTorqueLimits) {
  auto robot = RobotModel::Load(testing::RobotSpec("g1"));
  ExpectJointsMatchFacts(*robot, kG1, 29);
  EXPECT_EQ(robot->num_keypoints(), 13);
}

TEST(RobotModel, L7HasTheFactsSheetJointsRangesAndTorqueLimits) {
  auto robot = RobotModel::Load(testing::RobotSpec("l7"));
  ExpectJointsMatchFacts(*robot, kL7, 29);
  EXPECT_EQ(robot->num_keypoints(), 13);
}

TEST(RobotModel, TotalMassIsWithinOnePercentOfTheFactsSheet) {
  // G1 rev 1.0: 33.341 kg (G1.md §1); L7: 64.5555 kg (L7.md §6).
  EXPECT_NEAR(RobotModel::Load(testing::RobotSpec("g1"))->total_mass(), 33.341, 0.01 * 33.341);
  EXPECT_NEAR(RobotModel::Load(testing::RobotSpec("l7"))->total_mass(), 64.5555, 0.01 * 64.5555);
}

TEST(RobotModel, PayloadFeetAndImuAreTheDocumentedBodies) {
  for (const char* name : {"g1", "l7"}) {
    auto robot = RobotModel::Load(testing::RobotSpec(name));
    const mjModel* m = robot->model();
    EXPECT_STREQ(mj_id2name(m, mjOBJ_BODY, robot->payload_body_ids()[0]), "left_wrist_roll_link");
    EXPECT_STREQ(mj_id2name(m, mjOBJ_BODY, robot->payload_body_ids()[1]), "right_wrist_roll_link");
    EXPECT_STREQ(mj_id2name(m, mjOBJ_BODY, robot->foot_body_ids()[0]), "left_ankle_roll_link");
    EXPECT_STREQ(mj_id2name(m, mjOBJ_SITE, robot->imu_site_id()), "imu");
    EXPECT_EQ(m->site_bodyid[robot->imu_site_id()], robot->root_body_id());
  }
}

// heft eval --model: the same robot on another MJCF of it. A copy gives the
// same robot with that model's armature and torque limits; joints renamed
// or actuators reordered are refused, naming the joints at each index.
TEST(RobotModel, OnOtherMjcfTakesItsPhysicsAndRefusesOtherJoints) {
  auto g1 = RobotModel::Load(testing::RobotSpec("g1"));
  std::ifstream in(g1->mjcf_path());
  const std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  testing::TempDir dir;
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir.File(name)) << text;
    return dir.File(name);
  };
  // Another armature on one joint: taken from the other model, not refused.
  std::string heavier = xml;
  const std::string knee = "<joint name=\"left_knee_joint\"";
  ASSERT_NE(heavier.find(knee), std::string::npos);
  heavier.insert(heavier.find(knee) + knee.size(), " armature=\"0.05\"");
  auto other = RobotModel::OnOtherMjcf(*g1, write("heavier.xml", heavier));
  EXPECT_EQ(other->joint_names(), g1->joint_names());
  EXPECT_EQ(other->mjcf_path(), dir.File("heavier.xml"));
  EXPECT_EQ(other->model()->dof_armature[other->joint_dof_adr()[3]], 0.05);
  EXPECT_EQ(other->kp(), g1->kp());  // the spec's gains stay

  std::string renamed = std::regex_replace(xml, std::regex("\"left_knee_joint\""), "\"left_knee\"");
  std::string err = testing::ErrorOf([&] { RobotModel::OnOtherMjcf(*g1, write("renamed.xml", renamed)); });
  EXPECT_NE(err.find("renamed.xml: its actuated joints differ"), std::string::npos) << err;
  EXPECT_NE(err.find("3: 'left_knee' where g1 has 'left_knee_joint'"), std::string::npos) << err;

  // The first two motors swapped: the joint order differs at 0 and 1.
  const std::string first = "<motor name=\"left_hip_pitch\" joint=\"left_hip_pitch_joint\"";
  const std::string second = "<motor name=\"left_hip_roll\" joint=\"left_hip_roll_joint\"";
  std::string swapped = std::regex_replace(xml, std::regex(first), "@FIRST@");
  swapped = std::regex_replace(swapped, std::regex(second), first);
  swapped = std::regex_replace(swapped, std::regex("@FIRST@"), second);
  ASSERT_NE(swapped, xml);
  err = testing::ErrorOf([&] { RobotModel::OnOtherMjcf(*g1, write("swapped.xml", swapped)); });
  EXPECT_NE(err.find("0: 'left_hip_roll_joint' where g1 has 'left_hip_pitch_joint'"), std::string::npos) << err;
  EXPECT_NE(err.find("1: 'left_hip_pitch_joint' where g1 has 'left_hip_roll_joint'"), std::string::npos) << err;

  // A model without the spec's keypoint bodies (a vendor file before its
  // markers are added): the body is named.
  std::string bare = std::regex_replace(xml, std::regex("name=\"head_mimic\""), "name=\"head_marker\"");
  err = testing::ErrorOf([&] { RobotModel::OnOtherMjcf(*g1, write("bare.xml", bare)); });
  EXPECT_NE(err.find("head_mimic"), std::string::npos) << err;
  EXPECT_NE(err.find("bare.xml"), std::string::npos) << err;
}

TEST(PdController, ClampsAtTheTorqueLimit) {
  // kp (q* - q) - kd qd = 100 * 2 - 0 = 200 > 88.
  EXPECT_DOUBLE_EQ(PdTorque(2.0, 0.0, 0.0, 100.0, 5.0, 88.0), 88.0);
  EXPECT_DOUBLE_EQ(PdTorque(-2.0, 0.0, 0.0, 100.0, 5.0, 88.0), -88.0);
  // Inside the limit: 100 * 0.5 - 5 * 2 = 40.
  EXPECT_DOUBLE_EQ(PdTorque(0.5, 0.0, 2.0, 100.0, 5.0, 88.0), 40.0);
  // a = default + scale * clip(action, +-clip).
  EXPECT_DOUBLE_EQ(ActionToTarget(25.0, 0.1, 0.5, 10.0), 0.1 + 0.5 * 10.0);
  EXPECT_DOUBLE_EQ(ActionToTarget(-0.4, 0.1, 0.5, 10.0), 0.1 - 0.2);
}

// --- bad input -------------------------------------------------------------

std::string SpecWithAbsoluteMjcf(const std::string& robot) {
  std::string text = ReadFileOrThrow(testing::RobotSpec(robot));
  return std::regex_replace(text, std::regex("mjcf: \"\\.\\./\\.\\./"), "mjcf: \"" + SourceDir() + "/");
}

std::string LoadError(const std::string& path) {
  try {
    RobotModel::Load(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(RobotModel, MalformedMjcfErrorNamesTheFile) {
  testing::TempDir dir;
  const std::string mjcf = dir.File("broken.xml");
  std::ofstream(mjcf) << "<mujoco><worldbody><body name=\"a\"><geom type=\"sphere\" size=\"0.1\"/>";
  std::string spec = SpecWithAbsoluteMjcf("g1");
  spec = std::regex_replace(spec, std::regex("mjcf: \"[^\"]*\""), "mjcf: \"" + mjcf + "\"");
  const std::string spec_path = dir.File("g1.textproto");
  std::ofstream(spec_path) << spec;
  const std::string msg = LoadError(spec_path);
  EXPECT_NE(msg.find(mjcf), std::string::npos) << msg;
  EXPECT_NE(msg.find("does not compile"), std::string::npos) << msg;
}

TEST(RobotModel, SpecNamingAMissingBodyErrorNamesFileFieldAndValue) {
  testing::TempDir dir;
  std::string spec = SpecWithAbsoluteMjcf("g1");
  spec = std::regex_replace(spec, std::regex("\"left_knee_link\""), "\"left_kneee_link\"");
  const std::string spec_path = dir.File("g1.textproto");
  std::ofstream(spec_path) << spec;
  const std::string msg = LoadError(spec_path);
  EXPECT_NE(msg.find(spec_path), std::string::npos) << msg;
  EXPECT_NE(msg.find("keypoint_bodies[9]"), std::string::npos) << msg;
  EXPECT_NE(msg.find("left_kneee_link"), std::string::npos) << msg;
}

TEST(RobotModel, JointOrderMismatchErrorNamesFileFieldAndBothJoints) {
  testing::TempDir dir;
  auto spec = LoadTextProto<config::RobotSpec>(testing::RobotSpec("l7"));
  spec.set_mjcf(SourcePath("models/l7/l7.xml"));
  // Swap the first two joints.
  spec.mutable_joints()->SwapElements(0, 1);
  const std::string msg = [&] {
    try {
      RobotModel::FromSpec(spec, dir.File("l7_swapped.textproto"));
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  }();
  EXPECT_NE(msg.find("l7_swapped.textproto"), std::string::npos) << msg;
  EXPECT_NE(msg.find("joints[0].name"), std::string::npos) << msg;
  EXPECT_NE(msg.find("joint-order mismatch"), std::string::npos) << msg;
  EXPECT_NE(msg.find("left_hip_yaw_joint"), std::string::npos) << msg;
  EXPECT_NE(msg.find("left_hip_roll_joint"), std::string::npos) << msg;
}

TEST(RobotModel, TorqueLimitDisagreeingWithTheMjcfIsAnError) {
  auto spec = LoadTextProto<config::RobotSpec>(testing::RobotSpec("g1"));
  spec.set_mjcf(SourcePath("models/g1/g1.xml"));
  spec.mutable_joints(3)->set_torque_limit_nm(200.0);
  try {
    RobotModel::FromSpec(spec, "g1_edit.textproto");
    FAIL() << "expected heft::Error";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("joints[3].torque_limit_nm"), std::string::npos) << msg;
    EXPECT_NE(msg.find("200"), std::string::npos) << msg;
  }
}

TEST(RobotModel, CompilesInlineMjcfAndRejectsUnknownElements) {
  mjModel* m = CompileMjcfStringOrThrow(
      "<mujoco><worldbody><body><freejoint/><geom type=\"sphere\" size=\"0.1\"/></body></worldbody></mujoco>",
      "inline");
  ASSERT_NE(m, nullptr);
  mj_deleteModel(m);
  EXPECT_THROW(CompileMjcfStringOrThrow("<mujoco><worldbody><bogus/></worldbody></mujoco>", "inline"), Error);
}

}  // namespace
}  // namespace heft

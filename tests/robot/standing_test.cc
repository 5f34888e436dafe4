// Standing geometry of the G1 and L7 models against their facts sheets.
#include <algorithm>
#include <vector>

#include <gtest/gtest.h>

#include "heft/common/math.h"
#include "heft/robot/robot_model.h"
#include "heft/robot/robot_state.h"
#include "tests/testing/foot_oracle.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

// Lowest point of the foot collision geoms with the root at the origin,
// upright, joints at `q`; the standing root height is its negative.
double StandingRootHeight(const RobotModel& robot, const std::vector<double>& q) {
  const mjModel* m = robot.model();
  mjData* d = mj_makeData(m);
  const double origin[3] = {0, 0, 0}, identity[4] = {1, 0, 0, 0};
  WriteRobotQpos(robot, origin, identity, q.data(), d);
  mj_kinematics(m, d);
  const double lowest = std::min(testing::FootLowestZ(m, d, robot.foot_body_ids()[0]),
                                 testing::FootLowestZ(m, d, robot.foot_body_ids()[1]));
  mj_deleteData(d);
  return -lowest;
}

Vec3 KeypointAt(const RobotModel& robot, const std::vector<double>& q, double root_z, const char* body) {
  mjData* d = mj_makeData(robot.model());
  const double root[3] = {0, 0, root_z}, identity[4] = {1, 0, 0, 0};
  WriteRobotQpos(robot, root, identity, q.data(), d);
  mj_kinematics(robot.model(), d);
  const int id = mj_name2id(robot.model(), mjOBJ_BODY, body);
  const Vec3 x = Vec3From(d->xpos + 3 * id);
  mj_deleteData(d);
  return x;
}

TEST(Standing, G1PelvisHeightAtTheHeftDefaultPoseMatchesTheFactsSheet) {
  auto robot = RobotModel::Load(testing::RobotSpec("g1"));
  // G1.md §7: 0.79186 at q = 0, 0.77202 at HEFT's default pose.
  EXPECT_NEAR(StandingRootHeight(*robot, std::vector<double>(29, 0.0)), 0.79186, 0.02);
  EXPECT_NEAR(StandingRootHeight(*robot, robot->default_pos()), 0.77202, 0.02);
  EXPECT_NEAR(robot->spec().standing_root_height_m(), 0.77202, 1e-9);
}

TEST(Standing, L7PelvisHeightAtZeroAndInitPosesMatchesTheFactsSheet) {
  auto robot = RobotModel::Load(testing::RobotSpec("l7"));
  // L7.md §6: 0.91754 at q = 0 (= default_pos), 0.99165 at init_qpos.
  EXPECT_NEAR(StandingRootHeight(*robot, robot->default_pos()), 0.91754, 0.02);
  EXPECT_NEAR(StandingRootHeight(*robot, robot->init_pos()), 0.99165, 0.02);
}

TEST(Standing, KeypointsAtTheDefaultPoseMatchTheFactsSheets) {
  auto g1 = RobotModel::Load(testing::RobotSpec("g1"));
  // G1.md §6, HEFT default pose, pelvis z 0.77202.
  EXPECT_LT((KeypointAt(*g1, g1->default_pos(), 0.77202, "head_mimic") - Vec3(0.006, 0, 1.2260)).norm(), 0.01);
  EXPECT_LT((KeypointAt(*g1, g1->default_pos(), 0.77202, "left_hand_mimic") - Vec3(0.0415, 0.2273, 0.6069)).norm(), 0.01);
  EXPECT_LT((KeypointAt(*g1, g1->default_pos(), 0.77202, "right_knee_link") - Vec3(0.0930, -0.1186, 0.3458)).norm(), 0.01);
  auto l7 = RobotModel::Load(testing::RobotSpec("l7"));
  // L7.md §5, init_qpos, pelvis z 0.99165.
  EXPECT_LT((KeypointAt(*l7, l7->init_pos(), 0.99165, "head_mimic") - Vec3(0.05, 0, 1.5716)).norm(), 0.01);
  EXPECT_LT((KeypointAt(*l7, l7->init_pos(), 0.99165, "left_hand_mimic") - Vec3(0, 0.3411, 0.6779)).norm(), 0.01);
  EXPECT_LT((KeypointAt(*l7, l7->init_pos(), 0.99165, "left_knee_link") - Vec3(0.0798, 0.105, 0.4176)).norm(), 0.01);
}

}  // namespace
}  // namespace heft

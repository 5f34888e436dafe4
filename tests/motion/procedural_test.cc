// Procedural motions on G1 and L7: joint limits, planted feet that neither
// skate nor sink, achieved speed and heading, deterministic spec sets.
#include "heft/motion/procedural.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/robot/robot_model.h"
#include "heft/robot/robot_state.h"
#include "tests/testing/foot_oracle.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

std::shared_ptr<const RobotModel> LoadRobot(const std::string& name) {
  static std::shared_ptr<const RobotModel> g1, l7;
  auto& slot = name == "g1" ? g1 : l7;
  if (!slot) slot = RobotModel::Load(testing::RobotSpec(name));
  return slot;
}

// Lowest point of one foot's collision geoms with the robot at clip frame f
// (the shared test oracle, tests/testing/foot_oracle.h).
double FootLowest(const RobotModel& robot, const Clip& clip, int f, int side, mjData* d) {
  const mjModel* m = robot.model();
  const int nj = robot.num_joints();
  WriteRobotQpos(robot, &clip.root_pos[3 * f], &clip.root_quat[4 * f], &clip.joint_pos[f * nj], d);
  mj_kinematics(m, d);
  return testing::FootLowestZ(m, d, robot.foot_body_ids()[side]);
}

struct Metrics {
  double lowest = 1e9;           // lowest foot point over the clip (m)
  double stance_height = 0.0;    // max over frames of the lower foot's lowest point (m)
  double planted_speed = 0.0;    // mean horizontal speed of feet within 5 mm of the floor (m/s)
  double planted_speed_max = 0.0;
  int limit_violations = 0;      // joint values outside the central 90% of the range
  double speed_fwd = 0.0;        // mean velocity over the middle half, initial heading frame
  double speed_left = 0.0;
  double heading_change = 0.0;   // final minus initial root yaw (unwrapped)
};

Metrics Measure(const RobotModel& robot, const Clip& clip) {
  Metrics out;
  mjData* d = mj_makeData(robot.model());
  const int nj = robot.num_joints(), nb = robot.num_keypoints();
  double speed_sum = 0.0;
  int planted = 0;
  double yaw_prev = Yaw(QuatFromWxyz(&clip.root_quat[0]));
  for (int f = 0; f < clip.num_frames; ++f) {
    std::array<double, 2> low{};
    for (int side = 0; side < 2; ++side) {
      low[side] = FootLowest(robot, clip, f, side, d);
      if (low[side] < 0.005) {
        const double* v = &clip.body_lin_vel[(f * nb + robot.foot_keypoints()[side]) * 3];
        const double speed = std::hypot(v[0], v[1]);
        speed_sum += speed;
        out.planted_speed_max = std::max(out.planted_speed_max, speed);
        ++planted;
      }
    }
    out.lowest = std::min({out.lowest, low[0], low[1]});
    out.stance_height = std::max(out.stance_height, std::min(low[0], low[1]));
    for (int j = 0; j < nj; ++j) {
      const double lo = robot.joint_lower()[j], hi = robot.joint_upper()[j];
      const double q = clip.joint_pos[f * nj + j];
      if (q < lo + 0.05 * (hi - lo) || q > hi - 0.05 * (hi - lo)) ++out.limit_violations;
    }
    const double yaw = Yaw(QuatFromWxyz(&clip.root_quat[4 * f]));
    out.heading_change += std::atan2(std::sin(yaw - yaw_prev), std::cos(yaw - yaw_prev));
    yaw_prev = yaw;
  }
  mj_deleteData(d);
  out.planted_speed = planted > 0 ? speed_sum / planted : 0.0;
  const int a = clip.num_frames / 4, b = 3 * clip.num_frames / 4;
  const double dt = (b - a) / clip.fps;
  const Vec3 disp = Vec3From(&clip.root_pos[3 * b]) - Vec3From(&clip.root_pos[3 * a]);
  const Vec3 local = YawQuat(Yaw(QuatFromWxyz(&clip.root_quat[0]))).conjugate() * disp;
  out.speed_fwd = local.x() / dt;
  out.speed_left = local.y() / dt;
  return out;
}

ProceduralSpec Walk(double speed, double direction = 0.0, double turn = 0.0, double duration = 10.0) {
  ProceduralSpec s;
  s.name = "test_walk";
  s.kind = MotionKind::kWalk;
  s.speed_mps = speed;
  s.direction_rad = direction;
  s.turn_rate_rps = turn;
  s.duration_s = duration;
  return s;
}

ProceduralSpec Kind(MotionKind kind, double amplitude, double period, double duration = 8.0) {
  ProceduralSpec s;
  s.name = "test_motion";
  s.kind = kind;
  s.amplitude = amplitude;
  s.period_s = period;
  s.duration_s = duration;
  return s;
}

// Hand keypoint of `side` relative to the root, in the root heading frame.
Vec3 HandInHeadingFrame(const RobotModel& robot, const Clip& clip, int f, int side) {
  int k = -1;
  for (int i = 0; i < clip.num_bodies(); ++i) {
    const std::string& n = clip.body_names[i];
    if (n.find(side == 0 ? "left" : "right") != std::string::npos && n.find("hand") != std::string::npos) k = i;
  }
  EXPECT_GE(k, 0) << robot.name();
  const Vec3 rel = Vec3From(&clip.body_pos[(f * clip.num_bodies() + k) * 3]) - Vec3From(&clip.root_pos[3 * f]);
  return YawQuat(Yaw(QuatFromWxyz(&clip.root_quat[4 * f]))).conjugate() * rel;
}

class Procedural : public ::testing::TestWithParam<std::string> {
 protected:
  const RobotModel& robot() { return *LoadRobot(GetParam()); }
};

TEST_P(Procedural, EveryKindKeepsJointsInsideTheirSoftLimits) {
  std::vector<ProceduralSpec> specs = {Walk(1.0), Walk(-0.6), Walk(0.35, 1.5708), Walk(0.6, 0.0, -0.8),
                                       Kind(MotionKind::kSquat, 1.0, 2.5), Kind(MotionKind::kLift, 1.0, 3.0),
                                       Kind(MotionKind::kReach, 1.0, 2.0), Kind(MotionKind::kArmSwing, 1.0, 1.0),
                                       Kind(MotionKind::kStand, 1.0, 2.0)};
  ProceduralSpec turn = Walk(0.0, 0.0, 1.0);
  turn.kind = MotionKind::kTurn;
  specs.push_back(turn);
  for (const auto& spec : specs) {
    const Clip clip = GenerateMotion(robot(), spec);
    EXPECT_NO_THROW(clip.Validate());
    EXPECT_EQ(clip.fps, 50.0);
    EXPECT_EQ(clip.num_frames, static_cast<int>(std::lround(spec.duration_s * 50.0)) + 1);
    EXPECT_EQ(Measure(robot(), clip).limit_violations, 0) << GetParam() << " kind " << static_cast<int>(spec.kind);
  }
}

TEST_P(Procedural, PlantedFeetNeitherSkateNorSinkAndTheStanceFootStaysOnTheFloor) {
  ProceduralSpec turn = Walk(0.0, 0.0, 0.8);
  turn.kind = MotionKind::kTurn;
  for (const auto& spec : {Walk(0.5), Walk(1.0), Walk(-0.5), Walk(0.3, 1.5708), Walk(0.5, -0.6),
                           Walk(0.6, 0.0, 0.7), turn, Kind(MotionKind::kSquat, 1.0, 3.0),
                           Kind(MotionKind::kLift, 1.0, 3.0)}) {
    const Metrics m = Measure(robot(), GenerateMotion(robot(), spec));
    SCOPED_TRACE(GetParam() + " kind " + std::to_string(static_cast<int>(spec.kind)) + " v " +
                 std::to_string(spec.speed_mps) + " dir " + std::to_string(spec.direction_rad));
    EXPECT_GT(m.lowest, -0.001);           // no penetration
    EXPECT_LT(m.stance_height, 0.003);     // the lower foot touches the floor every frame
    EXPECT_LT(m.planted_speed, 0.02);      // mean horizontal speed of planted feet (m/s)
  }
}

TEST_P(Procedural, WalksReachTheRequestedVelocityInTheHeadingFrame) {
  struct Case {
    double speed, direction, fwd, left;
  };
  for (const Case& c : {Case{0.3, 0.0, 0.3, 0.0}, Case{0.8, 0.0, 0.8, 0.0}, Case{-0.4, 0.0, -0.4, 0.0},
                        Case{0.25, 1.5708, 0.0, 0.25}, Case{0.25, -1.5708, 0.0, -0.25},
                        Case{0.5, 0.6, 0.5 * std::cos(0.6), 0.5 * std::sin(0.6)}}) {
    const Metrics m = Measure(robot(), GenerateMotion(robot(), Walk(c.speed, c.direction)));
    SCOPED_TRACE(GetParam() + " v " + std::to_string(c.speed) + " dir " + std::to_string(c.direction));
    const double tolerance = 0.25 * std::abs(c.speed);
    EXPECT_NEAR(m.speed_fwd, c.fwd, tolerance);
    EXPECT_NEAR(m.speed_left, c.left, tolerance);
  }
}

TEST_P(Procedural, TurnsChangeTheHeadingAtTheRequestedRate) {
  for (double rate : {0.8, -0.5}) {
    for (MotionKind kind : {MotionKind::kTurn, MotionKind::kWalk}) {
      ProceduralSpec spec = Walk(kind == MotionKind::kTurn ? 0.0 : 0.5, 0.0, rate, 10.0);
      spec.kind = kind;
      const Clip clip = GenerateMotion(robot(), spec);
      const Metrics m = Measure(robot(), clip);
      SCOPED_TRACE(GetParam() + " rate " + std::to_string(rate));
      // The ramps in and out (and the final settle) take at most ~3 s of the 10.
      EXPECT_GT(m.heading_change * rate, 0.0);
      EXPECT_GT(std::abs(m.heading_change), 0.7 * std::abs(rate) * spec.duration_s);
      EXPECT_LT(std::abs(m.heading_change), 1.01 * std::abs(rate) * spec.duration_s);
      // Steady rate from the root's yaw rate over the middle of the clip.
      double sum = 0.0;
      int n = 0;
      for (int f = clip.num_frames / 3; f < 2 * clip.num_frames / 3; ++f, ++n) sum += clip.root_ang_vel[3 * f + 2];
      EXPECT_NEAR(sum / n, rate, 0.1 * std::abs(rate));
    }
  }
}

TEST_P(Procedural, MotionsStartAndEndAtTheInitPoseStandingOnTheFloor) {
  for (const auto& spec : {Walk(0.7), Walk(0.4, 0.0, 0.5), Kind(MotionKind::kSquat, 0.8, 2.0),
                           Kind(MotionKind::kReach, 0.8, 2.0), Kind(MotionKind::kArmSwing, 0.8, 1.5)}) {
    const Clip clip = GenerateMotion(robot(), spec);
    const int nj = robot().num_joints(), last = clip.num_frames - 1;
    for (int j = 0; j < nj; ++j) {
      EXPECT_NEAR(clip.joint_pos[j], robot().init_pos()[j], 1e-6) << robot().joint_names()[j];
      EXPECT_NEAR(clip.joint_pos[last * nj + j], robot().init_pos()[j], 1e-3) << robot().joint_names()[j];
      EXPECT_NEAR(clip.joint_vel[j], 0.0, 1e-3) << robot().joint_names()[j];
      EXPECT_NEAR(clip.joint_vel[last * nj + j], 0.0, 1e-3) << robot().joint_names()[j];
    }
    EXPECT_NEAR(clip.root_pos[2], robot().spec().standing_root_height_m(), 0.005);
    EXPECT_NEAR(clip.root_pos[3 * last + 2], robot().spec().standing_root_height_m(), 0.005);
  }
}

TEST_P(Procedural, SquatsLowerThePelvisWithBothFeetFixed) {
  const Clip clip = GenerateMotion(robot(), Kind(MotionKind::kSquat, 1.0, 3.0));
  double z_min = 1e9;
  for (int f = 0; f < clip.num_frames; ++f) z_min = std::min(z_min, clip.root_pos[3 * f + 2]);
  // A full-amplitude squat goes down by at least a sixth of the standing height.
  EXPECT_LT(z_min, robot().spec().standing_root_height_m() * (5.0 / 6.0));
  const int nb = clip.num_bodies(), last = clip.num_frames - 1;
  for (int side = 0; side < 2; ++side) {
    const int k = robot().foot_keypoints()[side];
    for (int f = 0; f < clip.num_frames; ++f) {
      for (int i = 0; i < 3; ++i) {
        EXPECT_NEAR(clip.body_pos[(f * nb + k) * 3 + i], clip.body_pos[k * 3 + i], 1e-4) << "frame " << f;
      }
    }
    EXPECT_EQ(clip.foot_contact[2 * last + side], 1);
  }
}

TEST_P(Procedural, ReachesMoveTheHandsForwardAndLiftsRaiseThem) {
  const Clip reach = GenerateMotion(robot(), Kind(MotionKind::kReach, 1.0, 3.0, 4.0));
  // One 3 s cycle from t = 0.5 s: both hands farthest at t = 2 s.
  const int peak = 100;
  for (int side = 0; side < 2; ++side) {
    EXPECT_GT(HandInHeadingFrame(robot(), reach, peak, side).x(), HandInHeadingFrame(robot(), reach, 0, side).x() + 0.2);
  }
  const Clip lift = GenerateMotion(robot(), Kind(MotionKind::kLift, 1.0, 3.0, 4.0));
  double highest = -1e9;
  for (int f = 0; f < lift.num_frames; ++f) highest = std::max(highest, HandInHeadingFrame(robot(), lift, f, 0).z());
  EXPECT_GT(highest, HandInHeadingFrame(robot(), lift, 0, 0).z() + 0.15);
}

INSTANTIATE_TEST_SUITE_P(ProceduralOn, Procedural, ::testing::Values("g1", "l7"),
                         [](const ::testing::TestParamInfo<std::string>& param) { return param.param; });

TEST(ProceduralSpecs, AreDeterministicPerSeedVariedAndUniquelyNamed) {
  const std::vector<ProceduralSpec> a = ProceduralSpecs(300, 7), b = ProceduralSpecs(300, 7);
  const std::vector<ProceduralSpec> c = ProceduralSpecs(300, 8);
  ASSERT_EQ(a.size(), 300u);
  std::set<std::string> names;
  std::set<int> kinds;
  int backward = 0, sideways = 0, turning = 0;
  bool differs = false;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].name, b[i].name);
    EXPECT_EQ(a[i].kind, b[i].kind);
    EXPECT_EQ(a[i].duration_s, b[i].duration_s);
    EXPECT_EQ(a[i].speed_mps, b[i].speed_mps);
    EXPECT_EQ(a[i].direction_rad, b[i].direction_rad);
    EXPECT_EQ(a[i].turn_rate_rps, b[i].turn_rate_rps);
    EXPECT_EQ(a[i].amplitude, b[i].amplitude);
    differs = differs || a[i].name != c[i].name;
    names.insert(a[i].name);
    kinds.insert(static_cast<int>(a[i].kind));
    EXPECT_GE(a[i].duration_s, 4.0);
    EXPECT_LE(a[i].duration_s, 12.0);
    if (a[i].kind == MotionKind::kWalk) {
      if (a[i].speed_mps < 0) ++backward;
      if (std::abs(std::sin(a[i].direction_rad)) > 0.5) ++sideways;
      if (a[i].turn_rate_rps != 0.0) ++turning;
      EXPECT_LE(std::abs(a[i].speed_mps), 1.0);
      EXPECT_GE(std::abs(a[i].speed_mps), 0.15);
    }
  }
  EXPECT_TRUE(differs);
  EXPECT_EQ(names.size(), a.size());
  EXPECT_EQ(kinds.size(), 7u);
  EXPECT_GT(backward, 10);
  EXPECT_GT(sideways, 10);
  EXPECT_GT(turning, 10);
  // Names read as kind, variant, main parameter and index.
  EXPECT_EQ(a[12].name.substr(a[12].name.size() - 4), "_012");
}

// Stratified: one of each of the 11 variants in turn, so 11 specs hold
// backward, sideways and diagonal walks, turns, squats, reaches, lifts...
TEST(ProceduralSpecs, StratifiedSetsHoldEveryVariantInTurn) {
  const std::vector<ProceduralSpec> a = ProceduralSpecs(22, 4042, /*stratified=*/true);
  std::set<std::string> variants;
  for (size_t i = 0; i < a.size(); ++i) {
    const std::string& n = a[i].name;
    // The variant: the name without its "_<value>_<index>" tail.
    const std::string variant = n.substr(0, n.rfind('_', n.rfind('_') - 1));
    if (i < 11) variants.insert(variant);
    // The second round repeats the first's variants in the same order
    // (walk_left and walk_right are one variant, sideways).
    const std::string first = a[i % 11].name.substr(0, a[i % 11].name.rfind('_', a[i % 11].name.rfind('_') - 1));
    if (first.rfind("walk_left", 0) == 0 || first.rfind("walk_right", 0) == 0) {
      EXPECT_TRUE(variant == "walk_left" || variant == "walk_right") << n;
    } else if (first.rfind("walk_diag", 0) == 0 || first.rfind("turn_", 0) == 0 || first.rfind("walk_turn", 0) == 0) {
      EXPECT_EQ(variant.substr(0, 5), first.substr(0, 5)) << n;
    } else {
      EXPECT_EQ(variant, first) << n;
    }
  }
  EXPECT_EQ(variants.size(), 11u);
  EXPECT_EQ(a[1].speed_mps < 0, true) << a[1].name;  // the backward walk
  // Spec i's parameters still depend only on the seed and i.
  const std::vector<ProceduralSpec> b = ProceduralSpecs(22, 4042, true);
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].name, b[i].name);
}

TEST(ProceduralSpecs, SlowWalksAreForwardBetweenPointTwoAndPointFourMetersPerSecond) {
  const std::vector<ProceduralSpec> specs = SlowWalkSpecs(50, 3);
  std::set<std::string> names;
  for (const auto& s : specs) {
    EXPECT_EQ(s.kind, MotionKind::kWalk);
    EXPECT_GE(s.speed_mps, 0.2);
    EXPECT_LE(s.speed_mps, 0.4);
    EXPECT_EQ(s.direction_rad, 0.0);
    EXPECT_EQ(s.turn_rate_rps, 0.0);
    names.insert(s.name);
  }
  EXPECT_EQ(names.size(), specs.size());
  EXPECT_EQ(specs[3].name, SlowWalkSpecs(50, 3)[3].name);
}

TEST(ProceduralSpecs, EverySpecOfASetGeneratesOnBothRobots) {
  for (const char* name : {"g1", "l7"}) {
    for (const auto& spec : ProceduralSpecs(11, 5)) {
      EXPECT_NO_THROW(GenerateMotion(*LoadRobot(name), spec).Validate()) << name << " " << spec.name;
    }
  }
}

TEST(ProceduralSpecs, OutOfRangeParametersAreRejectedNamingTheField) {
  ProceduralSpec bad = Kind(MotionKind::kSquat, 1.5, 2.0);
  try {
    GenerateMotion(*LoadRobot("g1"), bad);
    FAIL() << "expected heft::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("amplitude"), std::string::npos) << e.what();
  }
  EXPECT_THROW(GenerateMotion(*LoadRobot("g1"), Walk(0.5, 0.0, 0.0, 0.2)), Error);
  EXPECT_THROW(GenerateMotion(*LoadRobot("g1"), Walk(3.0)), Error);
}

}  // namespace
}  // namespace heft

#include "heft/sim/env_config.h"

#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/motion/builtin_clips.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/vector_env.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

using testing::ErrorOf;

TEST(EnvConfig, DefaultsAreThePapersTableValues) {
  const auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  // Table "Training hyperparameters".
  EXPECT_DOUBLE_EQ(c.physics_dt(), 0.005);
  EXPECT_DOUBLE_EQ(c.control_dt(), 0.020);
  EXPECT_EQ(SubstepsPerControlStep(c), 4);
  // Table "Reward terms for training": (w, sigma).
  const auto& r = c.reward();
  EXPECT_DOUBLE_EQ(r.root_position().weight(), 0.5);
  EXPECT_DOUBLE_EQ(r.root_position().sigma(), 0.3);
  EXPECT_DOUBLE_EQ(r.root_rotation().weight(), 0.5);
  EXPECT_DOUBLE_EQ(r.root_rotation().sigma(), 0.4);
  EXPECT_DOUBLE_EQ(r.root_linear_velocity().weight(), 1.0);
  EXPECT_DOUBLE_EQ(r.root_linear_velocity().sigma(), 1.0);
  EXPECT_DOUBLE_EQ(r.root_angular_velocity().weight(), 1.0);
  EXPECT_DOUBLE_EQ(r.root_angular_velocity().sigma(), 3.0);
  EXPECT_DOUBLE_EQ(r.keypoint_position().weight(), 2.0);
  EXPECT_DOUBLE_EQ(r.keypoint_position().sigma(), 0.3);
  EXPECT_DOUBLE_EQ(r.keypoint_linear_velocity().weight(), 1.0);
  EXPECT_DOUBLE_EQ(r.keypoint_linear_velocity().sigma(), 1.0);
  EXPECT_DOUBLE_EQ(r.keypoint_rotation().weight(), 2.0);
  EXPECT_DOUBLE_EQ(r.keypoint_rotation().sigma(), 0.4);
  EXPECT_DOUBLE_EQ(r.keypoint_angular_velocity().weight(), 1.0);
  EXPECT_DOUBLE_EQ(r.keypoint_angular_velocity().sigma(), 3.0);
  EXPECT_DOUBLE_EQ(r.joint_position().weight(), 1.0);
  EXPECT_DOUBLE_EQ(r.joint_position().sigma(), 0.5);
  EXPECT_DOUBLE_EQ(r.joint_velocity().weight(), 0.5);
  EXPECT_DOUBLE_EQ(r.joint_velocity().sigma(), 3.0);
  EXPECT_DOUBLE_EQ(r.survival().weight(), 3.0);
  EXPECT_DOUBLE_EQ(r.joint_velocity_regularizer().weight(), 5e-4);
  EXPECT_DOUBLE_EQ(r.action_rate_regularizer().weight(), 0.02);
  EXPECT_DOUBLE_EQ(r.reference_foot_air_time().weight(), 5.0);
  EXPECT_DOUBLE_EQ(r.dense_foot_contact().weight(), 1.0);
  EXPECT_DOUBLE_EQ(r.joint_position_limit().weight(), 1.0);
  EXPECT_DOUBLE_EQ(r.joint_torque_limit().weight(), 0.01);
  EXPECT_DOUBLE_EQ(r.soft_joint_limit_fraction(), 0.9);
  EXPECT_DOUBLE_EQ(r.soft_torque_limit_fraction(), 0.75);
  // Sec. WPC: 5 s windows, 30 kg grid top, ramp to full at p = 0.8, 12 deg cone.
  EXPECT_DOUBLE_EQ(c.payload().window_s(), 5.0);
  EXPECT_DOUBLE_EQ(c.payload().global_cap_kg(), 30.0);
  EXPECT_DOUBLE_EQ(c.payload().full_scale_progress(), 0.8);
  EXPECT_DOUBLE_EQ(c.payload().cone_deg(), 12.0);
  EXPECT_DOUBLE_EQ(c.payload().start_ramp_s(), 1.0);
  // Actor observation table: 8 previous actions.
  EXPECT_EQ(c.observation().previous_actions(), 8);
}

TEST(EnvConfig, ShippedConfigsLoad) {
  for (const char* name : {"g1_tracking", "l7_tracking"}) {
    const auto c = LoadEnvConfig(SourcePath(std::string("configs/env/") + name + ".textproto"));
    EXPECT_GT(c.num_envs(), 0);
    EXPECT_NE(c.robot().find("configs/robots/"), std::string::npos) << c.robot();
  }
}

TEST(EnvConfig, ControlStepThatIsNotAMultipleOfPhysicsIsRejected) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  c.set_control_dt(0.021);
  const std::string msg = ErrorOf([&] { ValidateEnvConfig(c, "my.textproto"); });
  EXPECT_NE(msg.find("my.textproto"), std::string::npos) << msg;
  EXPECT_NE(msg.find("control_dt"), std::string::npos) << msg;
  EXPECT_NE(msg.find("0.021"), std::string::npos) << msg;
}

TEST(EnvConfig, ReferenceStepsWithoutTheCurrentFrameAreRejected) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  c.mutable_observation()->clear_student_reference_steps();
  c.mutable_observation()->add_student_reference_steps(1);
  c.mutable_observation()->add_student_reference_steps(2);
  const std::string msg = ErrorOf([&] { ValidateEnvConfig(c, "cfg"); });
  EXPECT_NE(msg.find("observation.student_reference_steps"), std::string::npos) << msg;
}

TEST(EnvConfig, BadPayloadSplitAndConeAreRejected) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  c.mutable_payload()->set_split_min(0.8);
  c.mutable_payload()->set_split_max(0.2);
  EXPECT_NE(ErrorOf([&] { ValidateEnvConfig(c, "cfg"); }).find("payload.split_min"), std::string::npos);
  c = DefaultEnvConfig(testing::RobotSpec("g1"));
  c.mutable_payload()->set_cone_deg(95);
  EXPECT_NE(ErrorOf([&] { ValidateEnvConfig(c, "cfg"); }).find("payload.cone_deg"), std::string::npos);
}

TEST(EnvConfig, BadHorizontalTerminationAndActionScaleAreRejected) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  EXPECT_EQ(c.termination().root_xy_error_m(), 0.0);  // off: the paper has no horizontal term
  EXPECT_EQ(c.action().offset(), config::ActionConfig::DEFAULT_POSE);
  EXPECT_EQ(c.action().scale_multiplier(), 1.0);
  c.mutable_termination()->set_root_xy_error_m(-0.5);
  std::string msg = ErrorOf([&] { ValidateEnvConfig(c, "cfg"); });
  EXPECT_NE(msg.find("termination.root_xy_error_m"), std::string::npos) << msg;
  EXPECT_NE(msg.find("-0.5"), std::string::npos) << msg;
  c.mutable_termination()->set_root_xy_error_m(0.5);
  for (double bad : {0.0, -1.0, std::nan("")}) {
    c.mutable_action()->set_scale_multiplier(bad);
    msg = ErrorOf([&] { ValidateEnvConfig(c, "cfg"); });
    EXPECT_NE(msg.find("action.scale_multiplier"), std::string::npos) << msg;
  }
}

// physics: unset keeps the model file's solver; set fields reach the env's
// model copy; bad iterations and tolerances are rejected by field.
TEST(EnvConfig, PhysicsSolverOverridesTheModelsAndBadValuesAreRejected) {
  auto robot = RobotModel::Load(testing::RobotSpec("l7"));
  EXPECT_EQ(robot->model()->opt.solver, mjSOL_NEWTON);  // models/l7/l7.xml (heft bench solver)
  mjModel* m = mj_copyModel(nullptr, robot->model());
  ApplyPhysicsConfig(config::PhysicsConfig(), m);
  EXPECT_EQ(m->opt.solver, mjSOL_NEWTON);
  EXPECT_EQ(m->opt.iterations, robot->model()->opt.iterations);
  config::PhysicsConfig pgs;
  pgs.set_solver(config::PhysicsConfig::PGS);
  pgs.set_iterations(50);
  pgs.set_tolerance(1e-9);
  ApplyPhysicsConfig(pgs, m);
  EXPECT_EQ(m->opt.solver, mjSOL_PGS);
  EXPECT_EQ(m->opt.iterations, 50);
  EXPECT_EQ(m->opt.tolerance, 1e-9);
  mj_deleteModel(m);

  // The env's own model copy takes the override.
  auto ec = DefaultEnvConfig(testing::RobotSpec("l7"));
  ec.set_num_envs(1);
  *ec.mutable_physics() = pgs;
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 1.0)));
  VectorEnv env(ec, robot, motions);
  EXPECT_EQ(env.env(0).model()->opt.solver, mjSOL_PGS);
  EXPECT_EQ(env.env(0).model()->opt.iterations, 50);
  EXPECT_EQ(env.env(0).model()->opt.tolerance, 1e-9);

  auto c = DefaultEnvConfig(testing::RobotSpec("l7"));
  c.mutable_physics()->set_iterations(100000);
  EXPECT_NE(ErrorOf([&] { ValidateEnvConfig(c, "cfg"); }).find("cfg: field physics.iterations: value 100000: expected 1..10000"),
            std::string::npos);
  c.mutable_physics()->set_iterations(0);
  std::string msg = ErrorOf([&] { ValidateEnvConfig(c, "cfg"); });
  EXPECT_NE(msg.find("cfg: field physics.iterations: value 0: expected 1..10000"), std::string::npos) << msg;
  c.mutable_physics()->set_iterations(10);
  c.mutable_physics()->set_tolerance(-1);
  msg = ErrorOf([&] { ValidateEnvConfig(c, "cfg"); });
  EXPECT_NE(msg.find("cfg: field physics.tolerance: value -1: expected >= 0"), std::string::npos) << msg;
}

// disturbance_curriculum: the default is the paper's (full strength from the
// start); a ramp gives 0 before its start, 1 from its end, linear between.
TEST(EnvConfig, DisturbanceCurriculumRampsAndRejectsBadBounds) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  for (double p : {0.0, 0.5, 1.0}) EXPECT_EQ(DisturbanceStrength(c.disturbance_curriculum(), p), 1.0) << p;
  auto* dc = c.mutable_disturbance_curriculum();
  dc->set_start_progress(0.2);
  dc->set_full_progress(0.6);
  ValidateEnvConfig(c, "cfg");
  EXPECT_EQ(DisturbanceStrength(*dc, 0.0), 0.0);
  EXPECT_EQ(DisturbanceStrength(*dc, 0.2), 0.0);
  EXPECT_NEAR(DisturbanceStrength(*dc, 0.4), 0.5, 1e-12);
  EXPECT_EQ(DisturbanceStrength(*dc, 0.6), 1.0);
  EXPECT_EQ(DisturbanceStrength(*dc, 1.0), 1.0);
  dc->set_full_progress(0.1);  // before its start
  std::string msg = ErrorOf([&] { ValidateEnvConfig(c, "cfg"); });
  EXPECT_NE(msg.find("disturbance_curriculum.full_progress"), std::string::npos) << msg;
  EXPECT_NE(msg.find("0.1"), std::string::npos) << msg;
  dc->set_start_progress(-0.5);
  msg = ErrorOf([&] { ValidateEnvConfig(c, "cfg"); });
  EXPECT_NE(msg.find("disturbance_curriculum.start_progress"), std::string::npos) << msg;
  EXPECT_NE(msg.find("-0.5"), std::string::npos) << msg;
}

TEST(EnvConfig, BadTeacherHistoryIsRejected) {
  auto c = DefaultEnvConfig(testing::RobotSpec("g1"));
  c.mutable_observation()->set_teacher_previous_actions(-2);
  std::string msg = ErrorOf([&] { ValidateEnvConfig(c, "cfg"); });
  EXPECT_NE(msg.find("observation.teacher_previous_actions"), std::string::npos) << msg;
  c = DefaultEnvConfig(testing::RobotSpec("g1"));
  c.mutable_observation()->add_teacher_proprio_history_steps(0);
  c.mutable_observation()->add_teacher_proprio_history_steps(-3);
  msg = ErrorOf([&] { ValidateEnvConfig(c, "cfg"); });
  EXPECT_NE(msg.find("observation.teacher_proprio_history_steps[1]"), std::string::npos) << msg;
  EXPECT_NE(msg.find("-3"), std::string::npos) << msg;
}

TEST(EnvConfig, UnknownFieldInAFileNamesFileAndField) {
  testing::TempDir dir;
  const std::string path = dir.File("env.textproto");
  std::ofstream(path) << "robot: \"" << testing::RobotSpec("g1") << "\"\nreward { survivel { weight: 1 } }\n";
  const std::string msg = ErrorOf([&] { LoadEnvConfig(path); });
  EXPECT_NE(msg.find(path + ":2:"), std::string::npos) << msg;
  EXPECT_NE(msg.find("survivel"), std::string::npos) << msg;
}

}  // namespace
}  // namespace heft

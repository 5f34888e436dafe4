// The payload sweep at small scale (CSV, table, plot), `compare`'s inputs,
// and bad input: load grids, splits, a policy for the other robot.
#include "heft/eval/report.h"

#include <fstream>

#include <gtest/gtest.h>

#include "heft/eval/policy.h"
#include "heft/eval/sweep.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/motion_library.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/trainer.h"
#include "heft/sim/vector_env.h"
#include "heft/sim/env_config.h"
#include "tests/sim/sim_test_util.h"

namespace heft {
namespace {

using testing::ErrorOf;
using testing::LoadRobot;
using testing::QuietConfig;
using testing::TempDir;

bool Contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

int Count(const std::string& s, const std::string& part) {
  int n = 0;
  for (size_t at = s.find(part); at != std::string::npos; at = s.find(part, at + 1)) ++n;
  return n;
}

void HoldDefault(const VectorEnv& env, float* a) {
  std::fill_n(a, static_cast<size_t>(env.num_envs()) * env.num_joints(), 0.0f);
}

TEST(ParsePayloadGrid, ReadsLowHighStepAndSingleLoads) {
  EXPECT_EQ(ParsePayloadGrid("0:30:5"), (std::vector<double>{0, 5, 10, 15, 20, 25, 30}));
  EXPECT_EQ(ParsePayloadGrid("10"), (std::vector<double>{10}));
  EXPECT_EQ(ParsePayloadGrid("0:60:30"), (std::vector<double>{0, 30, 60}));
}

TEST(ParsePayloadGrid, GridsOutsideZeroToSixtyKgAndMalformedOnesAreClearErrors) {
  EXPECT_TRUE(Contains(ErrorOf([] { ParsePayloadGrid("0:70:5"); }), "<= 60 kg")) << ErrorOf([] { ParsePayloadGrid("0:70:5"); });
  EXPECT_TRUE(Contains(ErrorOf([] { ParsePayloadGrid("-5:30:5"); }), "0 <= low"));
  EXPECT_TRUE(Contains(ErrorOf([] { ParsePayloadGrid("65"); }), "60 kg"));
  EXPECT_TRUE(Contains(ErrorOf([] { ParsePayloadGrid("30:0:5"); }), "low <= high"));
  EXPECT_TRUE(Contains(ErrorOf([] { ParsePayloadGrid("0:30:7"); }), "whole number"));
  EXPECT_TRUE(Contains(ErrorOf([] { ParsePayloadGrid("0:30:0"); }), "step"));
  EXPECT_TRUE(Contains(ErrorOf([] { ParsePayloadGrid("0:abc:5"); }), "'abc' is not a number"));
  EXPECT_TRUE(Contains(ErrorOf([] { ParsePayloadGrid("0:30"); }), "low:high:step"));
}

TEST(ResolveEvalSplit, ASplitThatDoesNotExistIsAClearError) {
  TempDir dir;
  const std::string unknown = ErrorOf([&] { ResolveEvalSplit("d_foo", dir.path()); });
  EXPECT_TRUE(Contains(unknown, "split 'd_foo' does not exist")) << unknown;
  EXPECT_TRUE(Contains(unknown, "d_vr, d_random or d_dynamic")) << unknown;
  const std::string missing = ErrorOf([&] { ResolveEvalSplit("d_dynamic", dir.path()); });
  EXPECT_TRUE(Contains(missing, "split 'd_dynamic' does not exist")) << missing;
  EXPECT_TRUE(Contains(missing, "heft motion split")) << missing;
}

TEST(LoadEvalSplit, NamedSplitsMustHoldWhatTheirNameSays) {
  auto robot = LoadRobot("g1");
  TempDir dir;
  const std::string d_vr = dir.path() + "/d_vr", d_dynamic = dir.path() + "/d_dynamic", custom = dir.path() + "/custom";
  for (const auto& [path, split] : {std::pair{d_vr, std::string("d_vr")}, std::pair{d_dynamic, std::string("train")},
                                    std::pair{custom, std::string("train")}}) {
    MotionLibraryWriter w(path, robot->name(), robot->joint_names(), robot->keypoint_names(), 50.0, false);
    w.Add(MakeStandingClip(*robot, 1.0), nullptr, "builtin:standing", split);
    w.Finish();
  }
  // A D_VR clip without a raw stream; a training clip in D_dynamic.
  const std::string vr = ErrorOf([&] { LoadEvalSplit(ResolveEvalSplit("d_vr", dir.path()), *robot); });
  EXPECT_TRUE(Contains(vr, "has no raw stream")) << vr;
  const std::string dyn = ErrorOf([&] { LoadEvalSplit(ResolveEvalSplit("d_dynamic", dir.path()), *robot); });
  EXPECT_TRUE(Contains(dyn, "labeled split 'train'")) << dyn;
  // Any other library, by path, is taken as it is.
  EXPECT_EQ(LoadEvalSplit(ResolveEvalSplit(custom, dir.path()), *robot)->size(), 1u);
  // But it is for g1, not l7.
  const std::string robot_error = ErrorOf([&] { LoadEvalSplit(ResolveEvalSplit(custom, dir.path()), *LoadRobot("l7")); });
  EXPECT_TRUE(Contains(robot_error, "but --robot is 'l7'")) << robot_error;
}

TEST(LoadEvalPolicy, APolicyForTheOtherRobotIsAClearError) {
  auto g1 = LoadRobot("g1");
  TempDir dir;
  Checkpoint c;
  c.manifest.set_robot("g1");
  *c.manifest.mutable_config()->mutable_env_config() = QuietConfig(*g1);
  const std::string path = dir.path() + "/g1_student.ckpt";
  WriteCheckpoint(path, c);
  const std::string e = ErrorOf([&] { LoadEvalPolicy(path, *LoadRobot("l7")); });
  EXPECT_TRUE(Contains(e, "policy for robot 'g1', but --robot is 'l7'")) << e;
  EXPECT_TRUE(Contains(e, path)) << e;
  EXPECT_FALSE(ErrorOf([&] { LoadEvalPolicy(dir.path() + "/missing.ckpt", *g1); }).empty());
}

// --mask-privileged holds a teacher's privileged blocks at their training
// mean: the masked teacher acts differently, and bad names or policies that
// are not teacher checkpoints are clear errors.
TEST(LoadEvalPolicy, MaskedPrivilegedBlocksChangeATeachersActionsAndBadMasksAreClearErrors) {
  auto g1 = LoadRobot("g1");
  TempDir dir;
  config::TrainConfig tc;
  *tc.mutable_env_config() = QuietConfig(*g1);
  const EnvObsLayouts layouts = BuildObsLayouts(tc.env_config(), g1->num_joints(), g1->num_keypoints());
  RmaLearner learner(tc.network(), tc.ppo(), LearnerDimsFor(layouts, g1->num_joints()), 1, 1, 1);
  auto c = MakeTrainingCheckpoint(*g1, tc, layouts, learner, config::TrainConfig::TEACHER, 1, 64, 0.0);
  // A training mean far from what the env gives, so holding it shows.
  for (float& v : c.tensors.at("privileged_norm.mean").data) v = 3.0f;
  const std::string path = dir.path() + "/teacher.ckpt";
  WriteCheckpoint(path, c);

  VectorEnv env(QuietConfig(*g1), g1, testing::StandAndSway(*g1));
  env.Reset();
  std::vector<float> plain(g1->num_joints()), masked(g1->num_joints());
  LoadEvalPolicy(path, *g1, 1)->Act(env, plain.data());
  LoadEvalPolicy(path, *g1, 1, {"root_pos_error", "root_lin_vel"})->Act(env, masked.data());
  double moved = 0;
  for (int j = 0; j < g1->num_joints(); ++j) moved = std::max(moved, std::abs(double{plain[j]} - masked[j]));
  EXPECT_GT(moved, 1e-6) << "the masked teacher acted as the plain one";

  const std::string unknown = ErrorOf([&] { LoadEvalPolicy(path, *g1, 1, {"root_velocity"}); });
  EXPECT_TRUE(Contains(unknown, "'root_velocity': not a privileged block")) << unknown;
  EXPECT_TRUE(Contains(unknown, "root_lin_vel")) << unknown;
  c.manifest.set_phase(config::TrainConfig::STUDENT);
  WriteCheckpoint(path, c);
  const std::string student = ErrorOf([&] { LoadEvalPolicy(path, *g1, 1, {"root_lin_vel"}); });
  EXPECT_TRUE(Contains(student, "only a teacher checkpoint")) << student;
  EXPECT_TRUE(Contains(student, path)) << student;
}

TEST(PayloadSweep, ASmallSweepWritesTheCsvTableAndPlot) {
  auto robot = LoadRobot("g1");
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 1.5)));
  motions->Add(std::make_shared<Clip>(MakeSquatSwayClip(*robot, 1.5)));
  RolloutOptions o;
  o.num_threads = 2;
  const SweepResult r = RunPayloadSweep(QuietConfig(*robot), robot, motions, HoldDefault, {0, 20}, o, "hold", "builtin",
                                        /*keep_rollouts=*/true);
  ASSERT_EQ(r.rows.size(), 2u);
  EXPECT_EQ(r.rows[1].load_kg, 20);
  EXPECT_EQ(r.rows[0].metrics.rollouts, 2);
  ASSERT_EQ(r.rollouts.size(), 4u);
  EXPECT_EQ(r.rollouts[2].load_kg, 20);

  // CSV round trip.
  const std::string csv = SweepCsv(r.rows);
  const auto back = ParseSweepCsv(csv, "eval.csv");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].policy, "hold");
  EXPECT_EQ(back[1].robot, "g1");
  EXPECT_EQ(back[1].metrics.successes, r.rows[1].metrics.successes);
  EXPECT_NEAR(back[1].metrics.mpjpe_m, r.rows[1].metrics.mpjpe_m, 1e-6);
  EXPECT_EQ(back[1].metrics.frames, r.rows[1].metrics.frames);
  // Joint accelerations are measured (the rollouts carry joints and the
  // control period) and survive the round trip.
  EXPECT_GT(r.rows[1].metrics.joint_acc_radps2, 0.0);
  // The squat-sway clip's reference moves its joints: the reference's
  // acceleration is measured from frames that advance.
  EXPECT_GT(r.rows[1].metrics.ref_joint_acc_radps2, 0.0);
  EXPECT_NEAR(back[1].metrics.joint_acc_radps2, r.rows[1].metrics.joint_acc_radps2, 1e-5);
  EXPECT_NEAR(back[1].metrics.ref_joint_acc_radps2, r.rows[1].metrics.ref_joint_acc_radps2, 1e-5);
  EXPECT_TRUE(Contains(ErrorOf([&] { ParseSweepCsv("x\n", "bad.csv"); }), "bad.csv: line 1"));
  // An eval.csv from before the joint-acceleration columns still reads, the
  // two metrics not measured; a negative acceleration other than -1 is an
  // error naming the field.
  const std::string header = csv.substr(0, csv.find('\n'));
  const std::string old_header = header.substr(0, header.find(",joint_acc_radps2"));
  const auto old = ParseSweepCsv(old_header + "\nhold,g1,builtin,0,2,2,1,0.1,0.2,0.3,0.4,100,0.05\n", "old.csv");
  ASSERT_EQ(old.size(), 1u);
  EXPECT_EQ(old[0].metrics.joint_acc_radps2, -1.0);
  EXPECT_NEAR(old[0].metrics.mpjpe_local_m, 0.05, 1e-12);
  EXPECT_TRUE(Contains(ErrorOf([&] {
                         ParseSweepCsv(header + "\nhold,g1,builtin,0,2,2,1,0.1,0.2,0.3,0.4,100,0.05,-3,2\n", "neg.csv");
                       }),
                       "neg.csv: line 2: field 14 (joint_acc_radps2) '-3'"));
  EXPECT_EQ(Count(RolloutsCsv(r.rollouts), "\n"), 5);

  // Table: the paper's layout at 0 kg, then every load.
  const std::string md = ReportMarkdown(r.rows);
  EXPECT_TRUE(Contains(md, "| Policy | Success ↑ | MPJPE (m) ↓ | Root Vel Error (m/s) ↓ | Root Angvel Error (rad/s) ↓ |"))
      << md;
  EXPECT_TRUE(Contains(md, "**0 kg evaluation on builtin**")) << md;
  EXPECT_TRUE(Contains(md, "| hold | builtin | 20 |")) << md;
  EXPECT_TRUE(Contains(md, "| Joint acc (rad/s²) | Reference joint acc (rad/s²) | Frames |")) << md;

  // Plot: four panels, one series of two points each.
  const std::string svg = PayloadSweepSvg(r.rows, "g1 payload sweep");
  EXPECT_EQ(Count(svg, "class=\"panel\""), 4);
  EXPECT_EQ(Count(svg, "class=\"series\" data-policy=\"hold\""), 4);
  EXPECT_EQ(Count(svg, "class=\"point\""), 8);
  EXPECT_TRUE(Contains(svg, "data-metric=\"root_ang_vel_error_radps\""));
}

TEST(ReportMarkdown, ComparedRunsShareOneTableWithTheBestOfEachColumnInBold) {
  SweepRow a{"WPC", "l7", "d_dynamic", 0, {}}, b{"w/o expert", "l7", "d_dynamic", 0, {}};
  a.metrics.success = 0.73;
  a.metrics.mpjpe_m = 0.057;
  a.metrics.root_lin_vel_error_mps = 0.743;
  a.metrics.root_ang_vel_error_radps = 0.968;
  b.metrics.success = 0.64;
  b.metrics.mpjpe_m = 0.060;
  b.metrics.root_lin_vel_error_mps = 0.872;
  b.metrics.root_ang_vel_error_radps = 0.937;
  SweepRow a10 = a;
  a10.load_kg = 10;  // only one run has 10 kg: the table stays at 0 kg
  const std::string md = ReportMarkdown({a, b, a10});
  EXPECT_TRUE(Contains(md, "| WPC | **0.73** | **0.057** | **0.743** | 0.968 |")) << md;
  EXPECT_TRUE(Contains(md, "| w/o expert | 0.64 | 0.060 | 0.872 | **0.937** |")) << md;
  const std::string svg = PayloadSweepSvg({a, b, a10}, "compare");
  EXPECT_EQ(Count(svg, "class=\"series\""), 8);
}

}  // namespace
}  // namespace heft

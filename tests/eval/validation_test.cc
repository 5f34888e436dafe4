// Checkpoint selection (TrainConfig.validation): each validated checkpoint
// is a CSV row, the best so far an atomic copy; a resumed run keeps its
// best; bad rows and libraries get errors naming the file; a phase can start
// from its predecessor's best.
#include "heft/eval/validation.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/motion_library.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/trainer.h"
#include "heft/sim/env_config.h"
#include "tests/sim/sim_test_util.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

namespace fs = std::filesystem;
using config::TrainConfig;
using testing::ErrorOf;

bool Contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A tiny teacher-then-adapter run (as train_config_test's) validated on a
// 1 s standing clip.
class Validation : public ::testing::Test {
 protected:
  void SetUp() override {
    auto robot = testing::LoadRobot("g1");
    library_ = dir_.File("validation_clips");
    MotionLibraryWriter w(library_, robot->name(), robot->joint_names(), robot->keypoint_names(), 50.0, false);
    w.Add(MakeStandingClip(*robot, 1.0), nullptr, "builtin:standing");
    w.Finish();

    c_.mutable_env_config()->CopyFrom(DefaultEnvConfig(testing::RobotSpec("g1")));
    c_.mutable_env_config()->set_num_envs(2);
    c_.set_run_dir(dir_.File("run"));
    c_.set_max_iterations(2);
    c_.set_torch_threads(1);
    c_.set_log_every(0);
    c_.mutable_ppo()->set_rollout_length(4);
    c_.mutable_ppo()->set_minibatches(2);
    c_.mutable_network()->add_actor_hidden(16);
    c_.mutable_network()->add_critic_hidden(16);
    c_.mutable_network()->add_encoder_hidden(16);
    c_.mutable_network()->add_adapter_hidden(16);
    c_.mutable_network()->set_latent_dim(4);
    FinishTrainConfig(&c_, "test");
    Train(c_);  // the teacher
    c_.set_phase(TrainConfig::ADAPTER);
    c_.mutable_validation()->set_motions(library_);
    FinishTrainConfig(&c_, "test");
  }

  testing::TempDir dir_;
  std::string library_;
  TrainConfig c_;
};

TEST(ValidationRanking, MoreCompletedClipsFirstThenTheLowerScore) {
  ValidationRow a, b;
  a.metrics.successes = 8;
  a.score = 1.2;
  b.metrics.successes = 7;
  b.score = 0.4;
  EXPECT_TRUE(RanksAbove(a, b));  // a fall outranks any drift
  EXPECT_FALSE(RanksAbove(b, a));
  b.metrics.successes = 8;
  EXPECT_TRUE(RanksAbove(b, a));
  EXPECT_FALSE(RanksAbove(a, a));  // a tie keeps the earlier best

  EvalMetrics m;
  m.final_xy_error_m = 0.5;
  m.mpjpe_m = 0.3;
  m.mpjpe_local_m = 0.06;
  EXPECT_EQ(ValidationScore(m, config::ValidationConfig::FINAL_XY_ERROR), 0.5);
  EXPECT_EQ(ValidationScore(m, config::ValidationConfig::MPJPE), 0.3);
  EXPECT_EQ(ValidationScore(m, config::ValidationConfig::MPJPE_LOCAL), 0.06);
}

TEST_F(Validation, EachCheckpointIsARowAndTheBestIsACopy) {
  const TrainResult r = Train(c_);
  CheckpointSelector selector(c_);
  EXPECT_FALSE(selector.best().has_value());
  const ValidationRow row = selector.Validate(r.checkpoint);
  EXPECT_EQ(row.phase, "adapter");
  EXPECT_EQ(row.iteration, 2);
  EXPECT_EQ(row.metrics.rollouts, 1);
  EXPECT_GT(row.metrics.mpjpe_m, 0.0);
  EXPECT_EQ(row.score, row.metrics.final_xy_error_m);
  EXPECT_TRUE(row.best);
  EXPECT_EQ(selector.best_path(), BestCheckpointPath(c_.run_dir(), TrainConfig::ADAPTER));
  EXPECT_EQ(ReadAll(selector.best_path()), ReadAll(r.checkpoint));
  EXPECT_FALSE(fs::exists(selector.best_path() + ".tmp"));
  EXPECT_TRUE(selector.Covers("adapter", 2));
  EXPECT_FALSE(selector.Covers("adapter", 4));

  // The same checkpoint again: a tie, so the best stays the first row.
  EXPECT_FALSE(selector.Validate(r.checkpoint).best);

  // Deterministic: a resumed run's selector reads the rows and keeps the best.
  CheckpointSelector resumed(c_);
  ASSERT_TRUE(resumed.best().has_value());
  EXPECT_EQ(resumed.best()->iteration, 2);
  EXPECT_EQ(resumed.best()->score, row.score);  // the CSV round-trips the value exactly
  EXPECT_TRUE(resumed.Covers("adapter", 2));
  const std::string csv = ReadAll(selector.csv_path());
  EXPECT_TRUE(Contains(csv, "phase,iteration,frames,clips,successes,exy_m,mpjpe_m,mpjpe_local_m,metric,payload_kg,"
                            "library_crc32,best\n"))
      << csv;
  EXPECT_TRUE(Contains(csv, "adapter,2,")) << csv;
  EXPECT_TRUE(Contains(csv, ",FINAL_XY_ERROR,0,")) << csv;

  // Rows measured with another metric or on other clips are not ranked
  // against this run's: an error naming the file, line, field and values.
  auto other_metric = c_;
  other_metric.mutable_validation()->set_metric(config::ValidationConfig::MPJPE);
  const std::string metric = ErrorOf([&] { CheckpointSelector s(other_metric); });
  EXPECT_TRUE(Contains(metric, selector.csv_path() + ": line 2: field metric: value 'FINAL_XY_ERROR': this run's is "
                                                      "'MPJPE'"))
      << metric;
  auto other_load = c_;
  other_load.mutable_validation()->set_payload_kg(10);
  EXPECT_TRUE(Contains(ErrorOf([&] { CheckpointSelector s(other_load); }), "field payload_kg"));

  // Its best file gone: the next checkpoint validated becomes the best.
  fs::remove(selector.best_path());
  CheckpointSelector lost(c_);
  EXPECT_FALSE(lost.best().has_value());
  EXPECT_TRUE(lost.Validate(r.checkpoint).best);
  EXPECT_TRUE(fs::exists(lost.best_path()));

  // A best file no row names (its rows lost): refused, and left alone.
  const std::string best_bytes = ReadAll(lost.best_path());
  fs::remove(lost.csv_path());
  const std::string orphan = ErrorOf([&] { CheckpointSelector s(c_); });
  EXPECT_TRUE(Contains(orphan, "names no best row")) << orphan;
  EXPECT_EQ(ReadAll(lost.best_path()), best_bytes);
}

// heft train with a validation set: every checkpoint once, the final one
// included; a STUDENT phase also validates the adapter it starts from; a
// fresh run over old rows is refused.
TEST_F(Validation, TrainingValidatesEachCheckpointOnceAndTheStudentsStart) {
  c_.set_checkpoint_every(1);
  const ValidatedTraining a = TrainWithValidation(c_);
  ASSERT_TRUE(a.best.has_value());
  EXPECT_EQ(a.best_path, BestCheckpointPath(c_.run_dir(), TrainConfig::ADAPTER));
  std::string csv = ReadAll(a.csv_path);
  // Iterations 1 and 2 (the final save rewrites iteration 2: not again);
  // the teacher it started from has no student to validate.
  EXPECT_TRUE(Contains(csv, "\nadapter,1,")) << csv;
  EXPECT_TRUE(Contains(csv, "\nadapter,2,")) << csv;
  EXPECT_EQ(csv.find("\nadapter,2,"), csv.rfind("\nadapter,2,")) << csv;
  EXPECT_FALSE(Contains(csv, "teacher")) << csv;

  auto student = c_;
  student.set_phase(TrainConfig::STUDENT);
  student.set_start_from_best(true);
  const ValidatedTraining s = TrainWithValidation(student);
  csv = ReadAll(s.csv_path);
  EXPECT_EQ(s.csv_path, (fs::path(c_.run_dir()) / "validation" / "student.csv").string());
  EXPECT_TRUE(Contains(csv, "\nadapter," + std::to_string(a.best->iteration) + ",")) << csv;  // its start
  EXPECT_TRUE(Contains(csv, "\nstudent,1,")) << csv;
  EXPECT_TRUE(Contains(csv, "\nstudent,2,")) << csv;
  ASSERT_TRUE(s.best.has_value());

  // Resumed for one more iteration (a budget counts per sitting): one row.
  const size_t rows = std::count(csv.begin(), csv.end(), '\n');
  student.set_max_iterations(1);
  TrainWithValidation(student);
  csv = ReadAll(s.csv_path);
  EXPECT_EQ(static_cast<size_t>(std::count(csv.begin(), csv.end(), '\n')), rows + 1) << csv;
  EXPECT_TRUE(Contains(csv, "\nstudent,3,")) << csv;

  student.set_resume(false);
  const std::string fresh = ErrorOf([&] { TrainWithValidation(student); });
  EXPECT_TRUE(Contains(fresh, "resume: false")) << fresh;
}

TEST_F(Validation, ABadRowOrLibraryIsAClearErrorAndNothingIsOverwritten) {
  const TrainResult r = Train(c_);
  CheckpointSelector(c_).Validate(r.checkpoint);
  const std::string csv = CheckpointSelector(c_).csv_path();
  fs::copy_file(csv, csv + ".good");
  std::ofstream(csv, std::ios::app) << "adapter,4,32,1,1,oops,0.1,0.01,FINAL_XY_ERROR,0,00000000,0\n";
  const std::string before = ReadAll(csv);
  const std::string bad = ErrorOf([&] { CheckpointSelector s(c_); });
  EXPECT_TRUE(Contains(bad, csv)) << bad;
  EXPECT_TRUE(Contains(bad, "line 3")) << bad;
  EXPECT_TRUE(Contains(bad, "field exy_m: value 'oops'")) << bad;
  EXPECT_EQ(ReadAll(csv), before);

  // A library for another robot.
  auto l7 = testing::LoadRobot("l7");
  const std::string other = dir_.File("l7_clips");
  {
    MotionLibraryWriter w(other, l7->name(), l7->joint_names(), l7->keypoint_names(), 50.0, false);
    w.Add(MakeStandingClip(*l7, 1.0), nullptr, "builtin:standing");
    w.Finish();
  }
  auto c = c_;
  c.mutable_validation()->set_motions(other);
  const std::string robot = ErrorOf([&] { CheckpointSelector s(c); });
  EXPECT_TRUE(Contains(robot, "validation.motions")) << robot;
  EXPECT_TRUE(Contains(robot, "'l7'")) << robot;

  // Rows measured on other clips.
  const std::string other_g1 = dir_.File("other_clips");
  {
    auto g1 = testing::LoadRobot("g1");
    MotionLibraryWriter w(other_g1, g1->name(), g1->joint_names(), g1->keypoint_names(), 50.0, false);
    w.Add(MakeSquatSwayClip(*g1, 1.0), nullptr, "builtin:squat_sway");
    w.Finish();
  }
  c = c_;
  c.mutable_validation()->set_motions(other_g1);
  fs::copy_file(csv + ".good", csv, fs::copy_options::overwrite_existing);
  const std::string clips = ErrorOf([&] { CheckpointSelector s(c); });
  EXPECT_TRUE(Contains(clips, "field library_crc32")) << clips;

  // Clips that do not fit the env (30 fps against 50 Hz control).
  const std::string slow = dir_.File("slow_clips");
  {
    auto g1 = testing::LoadRobot("g1");
    MotionLibraryWriter w(slow, g1->name(), g1->joint_names(), g1->keypoint_names(), 30.0, false);
    Clip clip = MakeStandingClip(*g1, 1.0);
    clip.fps = 30.0;
    w.Add(clip, nullptr, "builtin:standing");
    w.Finish();
  }
  c.mutable_validation()->set_motions(slow);
  const std::string rate = ErrorOf([&] { CheckpointSelector s(c); });
  EXPECT_TRUE(Contains(rate, "validation.motions " + slow)) << rate;
  EXPECT_TRUE(Contains(rate, "control rate")) << rate;

  // A TEACHER phase has no predecessor to start from.
  c = c_;
  c.set_phase(TrainConfig::TEACHER);
  c.set_start_from_best(true);
  EXPECT_TRUE(Contains(ErrorOf([&] { FinishTrainConfig(&c, "cfg"); }), "field start_from_best"));

  // A validation without clips, or a load out of range.
  c = c_;
  c.mutable_validation()->clear_motions();
  EXPECT_TRUE(Contains(ErrorOf([&] { FinishTrainConfig(&c, "cfg"); }), "field validation.motions"));
  c = c_;
  c.mutable_validation()->set_payload_kg(-1);
  EXPECT_TRUE(Contains(ErrorOf([&] { FinishTrainConfig(&c, "cfg"); }), "validation.payload_kg"));
}

TEST_F(Validation, APhaseCanStartFromItsPredecessorsBest) {
  const TrainResult adapter = Train(c_);
  auto student = c_;
  student.set_phase(TrainConfig::STUDENT);
  student.set_start_from_best(true);
  // No best adapter yet: an error that says what to do.
  bool same_phase = true;
  const std::string none = ErrorOf([&] { PhaseStartCheckpoint(student, &same_phase); });
  EXPECT_TRUE(Contains(none, "best/adapter.ckpt")) << none;
  EXPECT_TRUE(Contains(none, "start_from_best")) << none;

  CheckpointSelector(c_).Validate(adapter.checkpoint);
  EXPECT_EQ(PhaseStartCheckpoint(student, &same_phase), BestCheckpointPath(c_.run_dir(), TrainConfig::ADAPTER));
  EXPECT_FALSE(same_phase);
  student.set_start_from_best(false);
  EXPECT_EQ(PhaseStartCheckpoint(student, &same_phase), adapter.checkpoint);
  // Once the phase has checkpoints of its own, it resumes them either way.
  student.set_start_from_best(true);
  const TrainResult s = Train(student);
  EXPECT_EQ(PhaseStartCheckpoint(student, &same_phase), s.checkpoint);
  EXPECT_TRUE(same_phase);
}

}  // namespace
}  // namespace heft

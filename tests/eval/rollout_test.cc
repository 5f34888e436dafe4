// The rollout runner in the G1 simulator with torch-free policies.
#include "heft/eval/rollout.h"

#include <gtest/gtest.h>

#include "heft/motion/builtin_clips.h"
#include "heft/wpc/expert.h"
#include "tests/sim/sim_test_util.h"

namespace heft {
namespace {

using testing::LoadRobot;
using testing::QuietConfig;

// PD targets on the clean reference's next frame (a torch-free tracker):
// the labeler's built-in reference expert.
void TrackReference(const VectorEnv& env, float* actions) {
  static ReferencePoseExpert expert;
  expert.Act(env, actions);
}

std::shared_ptr<MotionSet> Clips(const RobotModel& robot) {
  auto m = std::make_shared<MotionSet>();
  m->Add(std::make_shared<Clip>(MakeStandingClip(robot, 2.0)));   // 101 frames
  m->Add(std::make_shared<Clip>(MakeSquatSwayClip(robot, 2.0)));  // 101 frames
  return m;
}

TEST(MakeSegments, WholeClipsOrPiecesWithAShortTailDropped) {
  auto robot = LoadRobot("g1");
  MotionSet set;
  set.Add(std::make_shared<Clip>(MakeStandingClip(*robot, 7.5)));  // 376 frames
  set.Add(std::make_shared<Clip>(MakeStandingClip(*robot, 6.5)));  // 326 frames
  const auto whole = MakeSegments(set, 0.0);
  ASSERT_EQ(whole.size(), 2u);
  EXPECT_EQ(whole[0].horizon(), 375);
  EXPECT_EQ(whole[1].horizon(), 325);
  const auto pieces = MakeSegments(set, 3.0);
  // 7.5 s: [0,150], [150,300], [300,375] (75 steps >= 1 s kept);
  // 6.5 s: [0,150], [150,300], and a 25-step tail dropped.
  ASSERT_EQ(pieces.size(), 5u);
  EXPECT_EQ(pieces[2].start_frame, 300);
  EXPECT_EQ(pieces[2].end_frame, 375);
  EXPECT_EQ(pieces[2].segment, 2);
  EXPECT_EQ(pieces[4].motion, 1);
  EXPECT_EQ(pieces[4].end_frame, 300);
}

TEST(RunRollouts, TrackedClipsCompleteEveryFrameIncludingTheLast) {
  auto robot = LoadRobot("g1");
  auto motions = Clips(*robot);
  RolloutOptions o;
  o.rollouts_per_segment = 2;
  const auto r = RunRollouts(QuietConfig(*robot), robot, motions, TrackReference, o);
  ASSERT_EQ(r.size(), 4u);
  EXPECT_EQ(r[0].motion, (*motions)[0].name);
  EXPECT_EQ(r[1].repeat, 1);
  for (const auto& t : r) {
    EXPECT_TRUE(t.completed) << t.motion;
    EXPECT_EQ(t.horizon, 100);
    EXPECT_EQ(t.evaluated_frames(), 100);
    // The last recorded frame is the clip's last reference frame.
    EXPECT_DOUBLE_EQ(t.ref_root_pos[3 * 100 + 2], (*motions)[t.motion == (*motions)[0].name ? 0 : 1].clean->root_pos[3 * 100 + 2]);
  }
  const EvalMetrics m = ComputeMetrics(r);
  EXPECT_DOUBLE_EQ(m.success, 1.0);
  EXPECT_EQ(m.frames, 400);
  EXPECT_LT(m.mpjpe_m, 0.1);
}

TEST(RunRollouts, AFallTerminatesEarlyAndOnlyItsFramesBeforeTheFallCount) {
  auto robot = LoadRobot("g1");
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 6.0)));
  // Every joint driven to the end of its action range: the robot falls.
  auto flail = [](const VectorEnv& env, float* a) {
    std::fill_n(a, static_cast<size_t>(env.num_envs()) * env.num_joints(), 6.0f);
  };
  const auto r = RunRollouts(QuietConfig(*robot), robot, motions, flail, {});
  ASSERT_EQ(r.size(), 1u);
  EXPECT_FALSE(r[0].completed);
  EXPECT_GT(r[0].evaluated_frames(), 0);
  EXPECT_LT(r[0].evaluated_frames(), r[0].horizon);
  const EvalMetrics m = ComputeMetrics(r);
  EXPECT_DOUBLE_EQ(m.success, 0.0);
  EXPECT_EQ(m.frames, r[0].evaluated_frames());
}

TEST(RunRollouts, ResultsDoNotDependOnTheThreadCountOrBatchSize) {
  auto robot = LoadRobot("g1");
  auto motions = Clips(*robot);
  RolloutOptions a;
  a.num_threads = 1;
  a.payload_kg = 10;
  // Both threads busy (a batch of every segment on 2 threads), and one env
  // at a time.
  RolloutOptions b = a;
  b.num_threads = 2;
  RolloutOptions c = a;
  c.max_envs = 1;
  const EvalMetrics ma = EvaluatePolicy(QuietConfig(*robot), robot, motions, TrackReference, a);
  const EvalMetrics mb = EvaluatePolicy(QuietConfig(*robot), robot, motions, TrackReference, b);
  const EvalMetrics mc = EvaluatePolicy(QuietConfig(*robot), robot, motions, TrackReference, c);
  for (const EvalMetrics* m : {&mb, &mc}) {
    EXPECT_EQ(ma.frames, m->frames);
    EXPECT_EQ(ma.mpjpe_m, m->mpjpe_m);
    EXPECT_EQ(ma.root_lin_vel_error_mps, m->root_lin_vel_error_mps);
    EXPECT_EQ(ma.root_ang_vel_error_radps, m->root_ang_vel_error_radps);
  }
}

TEST(EvaluationEnvConfig, TurnsOffNoiseRandomizationAndPushesAndFixesAnEvenDownwardLoad) {
  auto robot = LoadRobot("g1");
  config::EnvConfig training = QuietConfig(*robot);
  training.mutable_randomization()->set_enabled(true);
  training.mutable_observation_noise()->set_enabled(true);
  training.mutable_payload()->set_enabled(true);
  training.mutable_payload()->set_curriculum(config::PayloadConfig::EPISODE);
  training.mutable_termination()->set_root_xy_error_m(0.5);  // a training aid (the CPU configs')
  RolloutOptions o;
  o.payload_kg = 20;
  const config::EnvConfig c = EvaluationEnvConfig(training, o);
  // Success is the paper's: no horizontal termination.
  EXPECT_EQ(c.termination().root_xy_error_m(), 0.0);
  EXPECT_EQ(c.termination().root_height_error_m(), training.termination().root_height_error_m());
  EXPECT_FALSE(c.randomization().enabled());
  EXPECT_FALSE(c.observation_noise().enabled());
  EXPECT_EQ(c.randomization().push_max_linear_mps(), 0.0);
  EXPECT_TRUE(c.payload().enabled());
  EXPECT_EQ(c.payload().fixed_load_kg(), 20.0);
  EXPECT_EQ(c.payload().split_min(), 0.5);
  EXPECT_EQ(c.payload().split_max(), 0.5);
  EXPECT_EQ(c.payload().cone_deg(), 0.0);
  EXPECT_EQ(c.payload().curriculum(), config::PayloadConfig::WINDOWED);
  o.payload_kg = 0;
  EXPECT_FALSE(EvaluationEnvConfig(training, o).payload().enabled());
  o.rollouts_per_segment = 0;
  EXPECT_THROW(EvaluationEnvConfig(training, o), Error);
}

}  // namespace
}  // namespace heft

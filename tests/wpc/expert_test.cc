#include "heft/wpc/expert.h"

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/trainer.h"
#include "heft/wpc/window_search.h"
#include "tests/wpc/wpc_test_util.h"

namespace heft {
namespace {

using testing::ErrorOf;

// A teacher (small networks) saved as a checkpoint for the G1 test env,
// with `hidden` privileged blocks hidden from its encoder. Its normalizers
// are moved off the fresh (0, 1) and its action head scaled up, so that
// the normalization, the encoder and the actor all shape the actions.
// Returns a learner sized for `num_envs` that holds the same tensors.
struct TeacherOptions {
  std::vector<std::string> hidden;  // encoder_hidden_blocks
  int latent_dim = 8;               // 0: no encoder
  config::TrainConfig::Phase phase = config::TrainConfig::TEACHER;
  double observation_clip = 0;      // 0: the default
};

std::unique_ptr<RmaLearner> WriteTeacherCheckpoint(const std::string& path, int num_envs,
                                                   const TeacherOptions& o = {}) {
  auto robot = testing::LoadRobot("g1");
  config::TrainConfig tc;
  *tc.mutable_env_config() = testing::TestExpertEnvConfig();
  for (const auto& block : o.hidden) tc.mutable_env_config()->mutable_observation()->add_encoder_hidden_blocks(block);
  auto* net = tc.mutable_network();
  net->add_actor_hidden(32);
  net->add_critic_hidden(32);
  net->add_encoder_hidden(16);
  net->set_latent_dim(o.latent_dim);
  net->add_adapter_hidden(16);
  if (o.observation_clip > 0) net->set_observation_clip(o.observation_clip);
  const EnvObsLayouts layouts = BuildObsLayouts(tc.env_config(), robot->num_joints(), robot->num_keypoints());
  const LearnerDims dims = LearnerDimsFor(layouts, robot->num_joints());
  RmaLearner fresh(tc.network(), tc.ppo(), dims, num_envs, 7, 1);
  Checkpoint c = MakeTrainingCheckpoint(*robot, tc, layouts, fresh, o.phase, 3, 0, 0);
  // Each normalizer its own pattern, so swapped statistics show.
  int salt = 0;
  for (const char* norm : {"teacher_norm", "privileged_norm"}) {
    auto& mean = c.tensors.at(std::string(norm) + ".mean").data;
    auto& var = c.tensors.at(std::string(norm) + ".var").data;
    for (size_t i = 0; i < mean.size(); ++i) {
      mean[i] = 0.05f * static_cast<float>((i + 3 * salt) % (7 + salt)) - 0.1f;
      var[i] = 0.5f + 0.25f * static_cast<float>((i + salt) % (5 + 2 * salt));
    }
    ++salt;
  }
  // The action head (the last Linear) initialized at 0.01 gain: scale it to O(1) actions.
  int last = 0;
  while (c.tensors.count("teacher_actor." + std::to_string(last + 2) + ".weight")) last += 2;
  for (float& w : c.tensors.at("teacher_actor." + std::to_string(last) + ".weight").data) w *= 100.0f;
  WriteCheckpoint(path, c);
  auto learner = std::make_unique<RmaLearner>(tc.network(), tc.ppo(), dims, num_envs, 7, 1);
  learner->ImportTensors(c.tensors, path);
  return learner;
}

// The torch-free expert gives the torch teacher's mean actions within
// 1e-5: with the encoder seeing every privileged input, with the root
// position error hidden from it (observation.encoder_hidden_blocks), with a
// small observation clip (so the clip binds), without an encoder
// (latent_dim 0), and from a student-phase checkpoint (which carries the
// teacher too).
TEST(LoadExpert, ActsWithTheCheckpointTeachersMeanActions) {
  struct Case {
    const char* name;
    TeacherOptions options;
  };
  TeacherOptions hidden, clipped, no_encoder, student;
  hidden.hidden = {"root_pos_error"};
  clipped.observation_clip = 0.5;
  no_encoder.latent_dim = 0;
  no_encoder.hidden = {"root_pos_error"};  // nothing reads it
  student.phase = config::TrainConfig::STUDENT;
  for (const Case& tc : {Case{"nothing hidden", {}}, Case{"root_pos_error hidden", hidden},
                         Case{"observation clip 0.5", clipped}, Case{"no encoder", no_encoder},
                         Case{"student-phase checkpoint", student}}) {
    SCOPED_TRACE(tc.name);
    testing::TempDir dir;
    const std::string path = dir.File("teacher.ckpt");
    auto learner = WriteTeacherCheckpoint(path, 3, tc.options);
    auto robot = testing::LoadRobot("g1");
    const LoadedExpert expert = LoadExpert(path, *robot);
    EXPECT_EQ(expert.manifest.robot(), "g1");
    EXPECT_EQ(expert.env_config.pd().gain_set(), config::PdConfig::STANDBY);

    auto c = expert.env_config;
    c.set_num_envs(3);
    VectorEnv env(c, robot, testing::StandAndSway(*robot));
    env.Reset();
    for (int step = 0; step < 20; ++step) env.Step(std::vector<float>(3 * robot->num_joints(), 0.1f).data());
    std::vector<float> got(3 * robot->num_joints()), want(got.size());
    expert.policy->Act(env, got.data());
    learner->ActDeterministic(ObsBatch{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()},
                              /*student=*/false, want.data());
    float largest = 0, sum = 0;
    for (size_t i = 0; i < got.size(); ++i) {
      largest = std::max(largest, std::abs(got[i] - want[i]));
      sum += std::abs(want[i]);
    }
    EXPECT_LT(largest, 1e-5f);
    EXPECT_GT(sum / got.size(), 0.05f) << "actions this small test little";
    std::printf("[ expert ] %s: largest |torch-free - torch| %.2e over %zu actions (mean |a| %.3f)\n", tc.name,
                largest, got.size(), sum / got.size());
  }
}

// The mask matters in that test: the same weights with the root position
// error hidden act otherwise, by more than 10x the 1e-5 the comparison
// with torch allows, so an unapplied mask would fail it.
TEST(LoadExpert, HidingAnEncoderBlockChangesTheActions) {
  testing::TempDir dir;
  TeacherOptions hidden;
  hidden.hidden = {"root_pos_error"};
  WriteTeacherCheckpoint(dir.File("all.ckpt"), 1);
  WriteTeacherCheckpoint(dir.File("hidden.ckpt"), 1, hidden);
  auto robot = testing::LoadRobot("g1");
  const LoadedExpert all = LoadExpert(dir.File("all.ckpt"), *robot);
  const LoadedExpert masked = LoadExpert(dir.File("hidden.ckpt"), *robot);
  auto c = all.env_config;
  c.set_num_envs(1);
  VectorEnv env(c, robot, testing::StandAndSway(*robot));
  env.Reset();
  for (int step = 0; step < 20; ++step) env.Step(std::vector<float>(robot->num_joints(), 0.1f).data());
  std::vector<float> a(robot->num_joints()), b(robot->num_joints());
  all.policy->Act(env, a.data());
  masked.policy->Act(env, b.data());
  float largest = 0;
  for (size_t i = 0; i < a.size(); ++i) largest = std::max(largest, std::abs(a[i] - b[i]));
  std::printf("[ expert ] hiding root_pos_error moves the actions by up to %.2e\n", largest);
  EXPECT_GT(largest, 1e-4f);
}

// A deployable export carries no teacher: refused, saying what is needed.
TEST(LoadExpert, RefusesADeployableExportNamingWhatItLacks) {
  const std::string student = SourcePath("models/g1/policies/student.policy");
  const std::string err = ErrorOf([&] { LoadExpert(student, *testing::LoadRobot("g1")); });
  EXPECT_NE(err.find("student.policy: no 'teacher_actor.0.weight' tensor: a training checkpoint is needed"),
            std::string::npos)
      << err;
}

// The labeler asks for its live rollouts' rows: each is bit-identical to
// the full batch's row, and the others are left as they were.
TEST(LoadExpert, ActsOnTheActiveRowsExactlyAsOnAll) {
  testing::TempDir dir;
  const std::string path = dir.File("teacher.ckpt");
  WriteTeacherCheckpoint(path, 3);
  auto robot = testing::LoadRobot("g1");
  auto c = testing::TestExpertEnvConfig();
  c.set_num_envs(3);
  VectorEnv env(c, robot, testing::StandAndSway(*robot));
  env.Reset();
  const int nq = robot->num_joints();
  auto reference = std::make_shared<ReferencePoseExpert>();
  const std::shared_ptr<ExpertPolicy> checkpoint = LoadExpert(path, *robot).policy;
  for (const std::shared_ptr<ExpertPolicy>& expert :
       {checkpoint, std::shared_ptr<ExpertPolicy>(reference),
        std::shared_ptr<ExpertPolicy>(std::make_shared<HoldPoseExpert>())}) {
    std::vector<float> all(3 * nq), some(3 * nq, 7.0f);
    expert->Act(env, all.data());
    const uint8_t active[3] = {1, 0, 1};
    expert->Act(env, some.data(), active);
    for (int i : {0, 2}) {
      for (int j = 0; j < nq; ++j) EXPECT_EQ(some[i * nq + j], all[i * nq + j]) << i << "/" << j;
    }
    // One live row: the one-candidate-per-round case.
    std::vector<float> one(3 * nq, 7.0f);
    const uint8_t middle[3] = {0, 1, 0};
    expert->Act(env, one.data(), middle);
    for (int j = 0; j < nq; ++j) EXPECT_EQ(one[nq + j], all[nq + j]) << j;
    for (int j = 0; j < nq; ++j) EXPECT_EQ(some[nq + j], 7.0f) << "an inactive row was written";
    const std::vector<float> before = some;
    const uint8_t none[3] = {0, 0, 0};
    expert->Act(env, some.data(), none);
    EXPECT_EQ(some, before);
  }
}

TEST(LoadExpert, LabelsWithACheckpointAreBitIdenticalAcrossRuns) {
  testing::TempDir dir;
  const std::string path = dir.File("teacher.ckpt");
  WriteTeacherCheckpoint(path, 1);
  auto robot = testing::LoadRobot("g1");
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(*robot, 6.0)));
  std::vector<WindowResult> runs;
  for (const auto& options : {LabelerOptions{1, 7, {}}, LabelerOptions{2, 7, {}}, LabelerOptions{1, 1, {}}}) {
    const LoadedExpert expert = LoadExpert(path, *robot);
    WindowLabeler labeler(expert.env_config, robot, motions, expert.policy, testing::TestSettings(), options);
    runs.push_back(labeler.Label(0, 1));
  }
  EXPECT_EQ(runs[0].survived, runs[1].survived);
  EXPECT_EQ(runs[0].steps_simulated, runs[1].steps_simulated);
  EXPECT_EQ(runs[0].cap_kg, runs[2].cap_kg);
  EXPECT_EQ(runs[0].rollouts, runs[2].rollouts);
  EXPECT_EQ(runs[0].survived.size(), 7u);
  // One candidate at a time and the whole grid at once run each candidate
  // on the same actions: each that both ran survived or fell alike.
  for (size_t j = 0; j < runs[2].survived.size(); ++j) {
    if (runs[2].survived[j] >= 0) {
      EXPECT_EQ(runs[2].survived[j], runs[0].survived[j]) << j;
    }
  }
}

TEST(LoadExpert, RejectsMissingFilesAndCheckpointsForAnotherRobot) {
  testing::TempDir dir;
  const std::string path = dir.File("teacher.ckpt");
  WriteTeacherCheckpoint(path, 1);
  EXPECT_EQ(ErrorOf([&] { LoadExpert(path, *testing::LoadRobot("l7")); }),
            path + ": field robot: the expert checkpoint is for robot 'g1', but the labeler runs 'l7'");
  EXPECT_NE(ErrorOf([&] { LoadExpert(dir.File("none.ckpt"), *testing::LoadRobot("g1")); }).find("none.ckpt"),
            std::string::npos);
  WriteFileAtomically(dir.File("junk.ckpt"), "HEFTCKPT but not really");
  EXPECT_NE(ErrorOf([&] { LoadExpert(dir.File("junk.ckpt"), *testing::LoadRobot("g1")); }).find("junk.ckpt"),
            std::string::npos);
}

}  // namespace
}  // namespace heft

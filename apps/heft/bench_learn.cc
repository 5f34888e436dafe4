// `heft bench learner` (PPO update throughput vs a raw libtorch loop) and
// `heft bench learn` (does the G1 teacher learn on 2 cores?).
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "apps/heft/commands.h"
#include "apps/heft/train_commands.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/eval/rollout.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/procedural.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/learner_benchmark.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/trainer.h"
#include "heft/sim/observation_layout.h"

namespace heft::cli {
namespace {

namespace fs = std::filesystem;

config::TrainConfig TeacherConfig(const std::string& robot) {
  return LoadTrainConfig(SourcePath("configs/train/" + robot + "_teacher.textproto"));
}

}  // namespace

int BenchLearner(const BenchLearnerOptions& o) {
  const config::TrainConfig tc = TeacherConfig(o.robot);
  auto robot = RobotModel::Load(tc.env_config().robot());
  const auto layouts = BuildObsLayouts(tc.env_config(), robot->num_joints(), robot->num_keypoints());
  const LearnerDims dims = LearnerDimsFor(layouts, robot->num_joints());
  config::NetworkConfig net = tc.network();
  if (o.paper_networks) {
    const config::TrainConfig paper = LoadTrainConfig(SourcePath("configs/train/" + o.robot + "_teacher_paper.textproto"));
    net = paper.network();
  }
  const int envs = tc.env_config().num_envs();
  std::printf("bench learner: %s teacher phase, obs teacher %d privileged %d critic %d, %d envs x %d steps, "
              "%d epochs x %d minibatches, %s networks, %d torch threads\n",
              robot->name().c_str(), dims.teacher_obs, dims.privileged_obs, dims.critic_obs, envs,
              tc.ppo().rollout_length(), tc.ppo().epochs(), tc.ppo().minibatches(), o.paper_networks ? "paper" : "CPU",
              tc.torch_threads());
  const LearnerBenchmark b = BenchmarkLearner(net, tc.ppo(), dims, envs, tc.torch_threads(), o.seconds);
  const double ratio = b.learner_samples_per_s / b.raw_samples_per_s;
  std::printf("PPO update: %.0f samples/s; raw libtorch fwd+bwd+Adam on the same nets and minibatches: %.0f samples/s\n",
              b.learner_samples_per_s, b.raw_samples_per_s);
  std::printf("robot=%s batch=%lld minibatch=%d learner_samples_per_s=%.0f raw_samples_per_s=%.0f ratio=%.3f\n",
              robot->name().c_str(), b.batch, b.minibatch, b.learner_samples_per_s, b.raw_samples_per_s, ratio);
  return 0;
}

int BenchLearn(const BenchLearnOptions& o) {
  if (!(o.minutes > 0)) ThrowError("--minutes {}: expected > 0", o.minutes);
  config::TrainConfig tc = TeacherConfig(o.robot);
  auto robot = RobotModel::Load(tc.env_config().robot());
  const std::string run = (fs::temp_directory_path() / ("heft_bench_learn_" + robot->name())).string();
  fs::remove_all(run);
  tc.set_run_dir(run);
  tc.set_max_minutes(o.minutes);
  tc.set_checkpoint_every(0);
  tc.set_checkpoint_every_minutes(o.report_minutes);
  // WPC at full scale over the run: the training load reaches its cap.
  tc.mutable_env_config()->mutable_payload()->set_global_cap_kg(o.payload_kg);

  // The standing clip plus slow procedural walks.
  auto motions = std::make_shared<MotionSet>();
  auto stand = std::make_shared<MotionSet>();
  auto walks = std::make_shared<MotionSet>();
  const auto standing = std::make_shared<Clip>(MakeStandingClip(*robot, 10.0));
  motions->Add(standing);
  stand->Add(standing);
  for (const auto& s : SlowWalkSpecs(o.walks, 5)) {
    auto clip = std::make_shared<Clip>(GenerateMotion(*robot, s));
    motions->Add(clip);
    walks->Add(clip);
  }
  std::printf("bench learn: %s teacher on standing + %d slow walks for %.0f min; every %.0f min: survival on standing "
              "with %.0f kg, MPJPE on the slow walks\n",
              robot->name().c_str(), o.walks, o.minutes, o.report_minutes, o.payload_kg);
  std::printf("%8s %12s %10s %14s %12s\n", "minutes", "frames", "frames/s", "survival", "mpjpe_m");
  double last_survival = 0, last_mpjpe = 0;
  auto evaluate = [&](const IterationReport& r) {
    if (r.checkpoint.empty()) return;
    const Checkpoint c = ReadCheckpoint(r.checkpoint);
    const auto layouts = BuildObsLayouts(tc.env_config(), robot->num_joints(), robot->num_keypoints());
    auto make_learner = [&](int envs) {
      const LearnerDims dims = LearnerDimsFor(layouts, robot->num_joints());
      auto l = std::make_unique<RmaLearner>(tc.network(), tc.ppo(), dims, envs, 1, tc.torch_threads());
      l->ImportTensors(c.tensors, r.checkpoint);
      return l;
    };
    // Survival: the standing clip under a fixed 10 kg load, 8 rollouts that
    // differ by their domain-randomization draw (friction, masses, COM,
    // gains, delay); success = the clip's end is reached.
    auto starts = std::make_shared<MotionSet>();
    for (int k = 0; k < 8; ++k) {
      auto clip = std::make_shared<Clip>(*standing);
      clip->name = "standing_" + std::to_string(k);
      starts->Add(clip);
    }
    RolloutOptions survival;
    survival.payload_kg = o.payload_kg;
    survival.randomize = true;
    survival.seed = 17;
    auto l8 = make_learner(8);
    const EvalMetrics s = EvaluatePolicy(tc.env_config(), robot, starts, [&](const VectorEnv& env, float* a) {
      l8->ActDeterministic(ObsBatch{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()}, false, a);
    }, survival);
    auto lw = make_learner(std::min<int>(32, static_cast<int>(walks->size())));
    const EvalMetrics w = EvaluatePolicy(tc.env_config(), robot, walks, [&](const VectorEnv& env, float* a) {
      lw->ActDeterministic(ObsBatch{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()}, false, a);
    });
    last_survival = s.success;
    last_mpjpe = w.mpjpe_m;
    std::printf("%8.1f %12lld %10.0f %13.1f%% %12.4f\n", r.seconds / 60.0, static_cast<long long>(r.frames),
                r.frames / std::max(1.0, r.seconds), 100.0 * s.success, w.mpjpe_m);
    std::fflush(stdout);
  };
  const TrainResult result = Train(tc, motions, evaluate);
  std::printf("robot=%s minutes=%.0f frames=%lld frames_per_s=%.0f survival_standing_%.0fkg=%.3f mpjpe_slow_walk_m=%.4f "
              "target_survival=0.95 target_mpjpe_m=0.05\n",
              robot->name().c_str(), o.minutes, static_cast<long long>(result.frames), result.frames_per_second,
              o.payload_kg, last_survival, last_mpjpe);
  return 0;
}

}  // namespace heft::cli

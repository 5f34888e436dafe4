// `heft bench learner` (PPO update throughput vs a raw libtorch loop) and
// `heft bench learn` (does the G1 teacher learn on 2 cores?).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <fmt/ranges.h>

#include "apps/heft/commands.h"
#include "apps/heft/train_commands.h"
#include "heft/common/cpu_time.h"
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
#include "heft/sim/vector_env.h"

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

namespace {

// Control steps per second of the env alone: the training config's envs and
// threads, the training clips, zero actions (the action offset's target),
// every observation group written as in training.
double MeasureEnvFps(const config::EnvConfig& ec, std::shared_ptr<const RobotModel> robot,
                     std::shared_ptr<const MotionSet> motions, double seconds) {
  VectorEnv env(ec, robot, motions);
  env.SetProgress(1.0);  // disturbances at full strength, as training ends
  env.Reset();
  std::vector<float> actions(static_cast<size_t>(env.num_envs()) * robot->num_joints(), 0.0f);
  for (int i = 0; i < 10; ++i) env.Step(actions.data());  // warm up
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  long long steps = 0;
  double elapsed = 0;
  while (elapsed < seconds) {
    for (int i = 0; i < 25; ++i) env.Step(actions.data());
    steps += 25;
    elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  }
  return static_cast<double>(steps) * env.num_envs() / elapsed;
}

std::shared_ptr<MotionSet> Generate(const RobotModel& robot, const std::vector<ProceduralSpec>& specs) {
  auto set = std::make_shared<MotionSet>();
  for (const auto& s : specs) set->Add(std::make_shared<Clip>(GenerateMotion(robot, s)));
  return set;
}

}  // namespace

int BenchLearn(const BenchLearnOptions& o) {
  if (!(o.minutes > 0) && o.max_frames <= 0) ThrowError("--minutes {}: expected > 0 (or give --frames)", o.minutes);
  if (o.max_frames < 0) ThrowError("--frames {}: expected >= 0", o.max_frames);
  if (o.walks < 1) ThrowError("--walks {}: expected >= 1", o.walks);
  const std::string config_path =
      o.config.empty() ? SourcePath("configs/train/" + o.robot + "_teacher.textproto") : o.config;
  config::TrainConfig tc = LoadTrainConfig(config_path);
  if (tc.phase() != config::TrainConfig::TEACHER) ThrowError("{}: field phase: bench learn trains a TEACHER", config_path);
  auto robot = RobotModel::Load(tc.env_config().robot());
  const std::string run = o.run_dir.empty()
                              ? (fs::temp_directory_path() / ("heft_bench_learn_" + robot->name())).string()
                              : o.run_dir;
  if (o.run_dir.empty()) fs::remove_all(run);
  tc.set_run_dir(run);
  // --frames alone is a frame budget (an A/B's): no time limit unless
  // --minutes is given too.
  const double minutes = o.max_frames > 0 && !o.minutes_given ? 0.0 : o.minutes;
  tc.set_max_minutes(minutes > 0 ? minutes : 0);
  tc.set_max_frames(o.max_frames);
  if (o.report_frames < 0) ThrowError("--report-frames {}: expected >= 0", o.report_frames);
  if (o.report_frames > 0) {
    const long long per_iteration =
        static_cast<long long>(tc.env_config().num_envs()) * std::max(1, tc.ppo().rollout_length());
    tc.set_checkpoint_every(static_cast<int>((o.report_frames + per_iteration - 1) / per_iteration));
    tc.set_checkpoint_every_minutes(0);
  } else {
    tc.set_checkpoint_every(0);
    tc.set_checkpoint_every_minutes(o.report_minutes);
  }
  if (o.seed > 0) {
    tc.set_seed(o.seed);
    tc.mutable_env_config()->set_seed(o.seed);
  }
  if (o.threads < 0) ThrowError("--threads {}: expected >= 0", o.threads);
  if (o.threads > 0) {
    tc.set_torch_threads(o.threads);
    tc.mutable_env_config()->set_num_threads(o.threads);
  }
  // WPC at full scale over the run: the training load reaches its cap.
  tc.mutable_env_config()->mutable_payload()->set_global_cap_kg(o.payload_kg);

  // Training: the standing clip, slow walks and slow walking turns (seeds 5
  // and 6). Held out: the same kinds from seeds 1005 and 1006, never trained on.
  std::vector<ProceduralSpec> train_specs = SlowWalkSpecs(o.walks, 5);
  for (const auto& t : SlowTurnSpecs(o.walks / 2, 6)) train_specs.push_back(t);
  auto motions = Generate(*robot, train_specs);
  const auto standing = std::make_shared<Clip>(MakeStandingClip(*robot, 10.0));
  motions->Add(standing);
  std::vector<ProceduralSpec> held_out_specs = SlowWalkSpecs(o.walks, 1005);
  for (const auto& t : SlowTurnSpecs(o.walks / 2, 1006)) held_out_specs.push_back(t);
  auto held_out = Generate(*robot, held_out_specs);

  // The evaluation's terminations are fixed (the paper's defaults, no
  // horizontal term), whatever the training config sets, so success means
  // the same for every config compared; e_XY reports the drift.
  config::EnvConfig eval_config = tc.env_config();
  eval_config.mutable_termination()->Clear();
  // --mask-privileged: the same teacher with those blocks hidden from its
  // encoder as well as the config's own.
  config::EnvConfig masked_config = tc.env_config();
  {
    const auto layouts = BuildObsLayouts(tc.env_config(), robot->num_joints(), robot->num_keypoints());
    for (const std::string& name : o.mask_privileged) {
      if (!layouts.privileged.Has(name)) {
        ThrowError("--mask-privileged: '{}': not a privileged block (expected one of {})", name,
                   layouts.privileged.Names());
      }
      const auto& hidden = masked_config.observation().encoder_hidden_blocks();
      if (std::find(hidden.begin(), hidden.end(), name) == hidden.end()) {
        masked_config.mutable_observation()->add_encoder_hidden_blocks(name);
      }
    }
  }
  const bool masked_pass = !o.mask_privileged.empty();
  // A set of blocks: sorted, once each, whatever order the command line gave.
  std::vector<std::string> mask_list(o.mask_privileged.begin(), o.mask_privileged.end());
  std::sort(mask_list.begin(), mask_list.end());
  mask_list.erase(std::unique(mask_list.begin(), mask_list.end()), mask_list.end());
  const std::string masked_names = fmt::format("{}", fmt::join(mask_list, ","));

  std::printf("bench learn: %s teacher (%s), seed %llu, on standing + %d slow walks + %d slow turns for %s; every "
              "%s: survival on standing with %.0f kg, and on %zu held-out slow walks and turns: success, "
              "e_XY, root-relative and world MPJPE, joint acceleration\n",
              robot->name().c_str(), config_path.c_str(), static_cast<unsigned long long>(tc.seed()), o.walks,
              o.walks / 2,
              o.max_frames > 0 ? fmt::format("{} frames", o.max_frames).c_str()
                               : fmt::format("{:.0f} min", o.minutes).c_str(),
              o.report_frames > 0 ? fmt::format("{} frames", o.report_frames).c_str()
                                  : fmt::format("{:.0f} min", o.report_minutes).c_str(),
              o.payload_kg, held_out->size());
  double last_survival = 0;
  EvalMetrics last_walk, last_masked;
  double eval_cpu = 0;
  struct Threshold {
    double success;
    const char* label;
    long long frames = -1;
    double cpu_s = -1;
  };
  Threshold thresholds[] = {{0.5, "0.5"}, {0.8, "0.8"}};
  // The learning curve, one row per evaluation, kept in the run directory so
  // that a run resumed in a later sitting continues its frames, CPU-seconds
  // and thresholds (frames are the run's; time and CPU restart per sitting).
  const std::string curve_path = (fs::path(run) / "learning_curve.csv").string();
  double cpu_offset = 0, minutes_offset = 0;
  // The joint-acceleration column (last): a curve written before it resumes
  // without it.
  bool acc_column = true;
  {
    std::ifstream in(curve_path);
    std::string line;
    int rows = 0;
    while (std::getline(in, line)) {
      if (!line.empty() && line[0] == 'f') {  // the header
        const bool masked_columns = line.find(",masked_success") != std::string::npos;
        acc_column = line.find(",joint_acc_walk_radps2") != std::string::npos;
        if (masked_columns != masked_pass) {
          ThrowError("{}: header '{}': the curve was written {} --mask-privileged; resume it the same way", curve_path,
                     line, masked_columns ? "with" : "without");
        }
        continue;
      }
      if (line.empty()) continue;
      long long frames = 0;
      double cpu = 0, row_minutes = 0, survival = 0, success = 0;
      if (std::sscanf(line.c_str(), "%lld,%lf,%lf,%lf,%lf", &frames, &cpu, &row_minutes, &survival, &success) != 5) {
        ThrowError("{}: row {}: '{}' is not frames,train_cpu_s,train_minutes,survival,success,...", curve_path,
                   rows + 1, line);
      }
      ++rows;
      cpu_offset = cpu;
      minutes_offset = row_minutes;
      for (auto& t : thresholds) {
        if (t.frames < 0 && success >= t.success) {
          t.frames = frames;
          t.cpu_s = cpu;
        }
      }
    }
    // Which blocks the masked columns hid (a side file: the CSV keeps its columns).
    const std::string mask_path = (fs::path(run) / "mask_privileged.txt").string();
    if (rows > 0 && !fs::exists(mask_path)) {
      std::ofstream(mask_path) << masked_names << "\n";  // a curve from before the side file: from now on
    } else if (rows > 0) {
      std::ifstream mask_in(mask_path);
      std::string written;
      std::getline(mask_in, written);
      if (written != masked_names) {
        ThrowError("{}: the curve's masked columns hid '{}'; --mask-privileged gives '{}'", mask_path, written,
                   masked_names);
      }
    }
    if (rows > 0) {
      std::printf("resuming the learning curve of %s: %d rows, %.0f training CPU-s so far\n", curve_path.c_str(), rows,
                  cpu_offset);
      // A time budget is the whole run's: a resumed run trains what is left
      // of it (the curve's last row is the last checkpoint's time).
      if (tc.max_minutes() > 0) {
        if (minutes_offset >= tc.max_minutes()) {
          ThrowError("{}: the run already trained {:.1f} of its {:.1f} minutes (--minutes)", curve_path,
                     minutes_offset, tc.max_minutes());
        }
        tc.set_max_minutes(tc.max_minutes() - minutes_offset);
        std::printf("resuming at minute %.1f: %.1f minutes left of the budget\n", minutes_offset, tc.max_minutes());
      }
    } else {
      fs::create_directories(run);
      acc_column = true;  // a fresh header (also over a header-only file of an older run)
      std::ofstream(curve_path) << "frames,train_cpu_s,train_minutes,survival,success,exy_m,mpjpe_local_m,mpjpe_m"
                                << (masked_pass ? ",masked_success,masked_exy_m,masked_mpjpe_local_m" : "")
                                << ",joint_acc_walk_radps2\n";
      std::ofstream(mask_path) << masked_names << "\n";
    }
  }
  // After the curve's checks, so that a refused resume costs no env measurement.
  const double env_fps = MeasureEnvFps(tc.env_config(), robot, motions, o.env_seconds);
  std::printf("env alone (%d envs, %d threads, zero actions): %.0f frames/s\n", tc.env_config().num_envs(),
              tc.env_config().num_threads(), env_fps);
  std::printf("%8s %12s %10s %10s %10s %9s %9s %11s %11s %9s", "minutes", "frames", "cpu_s", "frames/s", "survival",
              "success", "exy_m", "mpjpe_loc_m", "mpjpe_m", "jacc");
  if (masked_pass) std::printf("   masked %s: %9s %9s %11s", masked_names.c_str(), "success", "exy_m", "mpjpe_loc_m");
  std::printf("\n");
  const double cpu_start = CpuSeconds();
  long long last_evaluated_frames = -1;
  auto evaluate = [&](const IterationReport& r) {
    if (r.checkpoint.empty() || r.frames == last_evaluated_frames) return;
    last_evaluated_frames = r.frames;
    const double eval_cpu_start = CpuSeconds();
    // Training CPU so far: the process's, less the earlier evaluations', plus
    // the earlier sittings'.
    const double train_cpu = cpu_offset + eval_cpu_start - cpu_start - eval_cpu;
    const double train_minutes = minutes_offset + r.seconds / 60.0;
    const Checkpoint c = ReadCheckpoint(r.checkpoint);
    const auto layouts = BuildObsLayouts(tc.env_config(), robot->num_joints(), robot->num_keypoints());
    const auto masked_layouts = BuildObsLayouts(masked_config, robot->num_joints(), robot->num_keypoints());
    auto make_learner = [&](int envs, bool masked = false) {
      const LearnerDims dims = LearnerDimsFor(masked ? masked_layouts : layouts, robot->num_joints());
      auto l = std::make_unique<RmaLearner>(tc.network(), tc.ppo(), dims, envs, 1, tc.torch_threads());
      l->ImportTensors(c.tensors, r.checkpoint);
      return l;
    };
    // Survival: the standing clip under a fixed load, 8 rollouts that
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
    const EvalMetrics s = EvaluatePolicy(eval_config, robot, starts, [&](const VectorEnv& env, float* a) {
      l8->ActDeterministic(ObsBatch{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()}, false, a);
    }, survival);
    // The held-out walks, with the encoder as trained or with --mask-privileged's blocks hidden too.
    auto walks = [&](bool masked) {
      auto l = make_learner(std::min<int>(32, static_cast<int>(held_out->size())), masked);
      return EvaluatePolicy(eval_config, robot, held_out, [&](const VectorEnv& env, float* a) {
        l->ActDeterministic(ObsBatch{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()}, false, a);
      });
    };
    const EvalMetrics w = walks(false);
    const EvalMetrics m = masked_pass ? walks(true) : EvalMetrics();
    eval_cpu += CpuSeconds() - eval_cpu_start;
    last_survival = s.success;
    last_walk = w;
    last_masked = m;
    for (auto& t : thresholds) {
      if (t.frames < 0 && w.success >= t.success) {
        t.frames = r.frames;
        t.cpu_s = train_cpu;
      }
    }
    std::printf("%8.1f %12lld %10.0f %10.0f %9.1f%% %9.3f %9.3f %11.4f %11.4f %9.1f", train_minutes,
                static_cast<long long>(r.frames), train_cpu, r.frames / std::max(1.0, 60.0 * train_minutes),
                100.0 * s.success, w.success, w.final_xy_error_m, w.mpjpe_local_m, w.mpjpe_m, w.joint_acc_radps2);
    if (masked_pass) {
      std::printf("   masked %s: %9.3f %9.3f %11.4f", masked_names.c_str(), m.success, m.final_xy_error_m,
                  m.mpjpe_local_m);
    }
    std::printf("\n");
    std::ofstream(curve_path, std::ios::app)
        << fmt::format("{},{:.1f},{:.2f},{:.4f},{:.4f},{:.4f},{:.5f},{:.5f}", r.frames, train_cpu, train_minutes,
                       s.success, w.success, w.final_xy_error_m, w.mpjpe_local_m, w.mpjpe_m)
        << (masked_pass ? fmt::format(",{:.4f},{:.4f},{:.5f}", m.success, m.final_xy_error_m, m.mpjpe_local_m) : "")
        << (acc_column ? fmt::format(",{:.2f}", w.joint_acc_radps2) : "") << "\n";
    std::fflush(stdout);
  };
  const TrainResult result = Train(tc, motions, evaluate);
  const double train_cpu = cpu_offset + CpuSeconds() - cpu_start - eval_cpu;
  // The final checkpoint is evaluated too (the budget rarely ends on a report).
  {
    IterationReport last;
    last.checkpoint = result.checkpoint;
    last.iteration = result.iterations;
    last.frames = result.frames;
    last.seconds = result.frames_per_second > 0 ? result.frames / result.frames_per_second : 0.0;
    evaluate(last);
  }
  const double train_fps = result.frames_per_second;
  std::printf("training: %lld frames, %.0f frames/s (this sitting), %.0f training CPU-s (all sittings), env alone "
              "%.0f frames/s: train/env %.3f; learning curve in %s\n",
              static_cast<long long>(result.frames), train_fps, train_cpu, env_fps, train_fps / env_fps,
              curve_path.c_str());
  auto threshold_text = [](const Threshold& t) {
    return t.frames < 0 ? fmt::format("frames_to_success_{0}=never cpu_s_to_success_{0}=never", t.label)
                        : fmt::format("frames_to_success_{0}={1} cpu_s_to_success_{0}={2:.0f}", t.label, t.frames,
                                      t.cpu_s);
  };
  std::printf("robot=%s seed=%llu minutes=%.1f frames=%lld cpu_s=%.0f train_fps=%.0f env_fps=%.0f train_over_env=%.3f "
              "success_walk=%.3f mpjpe_local_walk_m=%.4f exy_walk_m=%.3f mpjpe_walk_m=%.4f survival_standing_%.0fkg=%.3f "
              "joint_acc_walk_radps2=%.1f ref_joint_acc_walk_radps2=%.1f %s %s%s\n",
              robot->name().c_str(), static_cast<unsigned long long>(tc.seed()), minutes,
              static_cast<long long>(result.frames), train_cpu, train_fps, env_fps, train_fps / env_fps,
              last_walk.success, last_walk.mpjpe_local_m, last_walk.final_xy_error_m, last_walk.mpjpe_m, o.payload_kg,
              last_survival, last_walk.joint_acc_radps2, last_walk.ref_joint_acc_radps2,
              threshold_text(thresholds[0]).c_str(), threshold_text(thresholds[1]).c_str(),
              masked_pass ? fmt::format(" masked={} success_walk_masked={:.3f} exy_walk_masked_m={:.3f} "
                                        "mpjpe_local_walk_masked_m={:.4f}",
                                        masked_names, last_masked.success, last_masked.final_xy_error_m,
                                        last_masked.mpjpe_local_m)
                                .c_str()
                          : "");
  return 0;
}

}  // namespace heft::cli

// `heft bench sim`: control steps/s of the batched env against bare
// mj_step x substeps on the same model, same run, 1 and 2 threads.
//
// Both hold the robot's init pose with the standby PD gains on the standing
// clip, so they simulate the same standing contact state: randomization and
// pushes (which change the physics) are off in the env; observation noise,
// payload sampling, rewards and the termination checks stay on. Each env
// starts at the clip's first frame, and the clip outlasts the run, so no
// env resets inside it: a reset puts the robot back at the reference pose,
// and the settling after it is physics the bare loop does not do (on L7,
// Newton takes 3-4 iterations per step there against 1 at rest). The
// `ratio` is then the cost of observations, rewards and bookkeeping alone.
// A second env row, informational, starts each env at a uniform frame of a
// 10 s clip, as training does, so that episodes end and reset inside the
// run: its ratio is that bookkeeping plus the resets and their settling.
// Both dispatch once per control step (a batched env must: the policy runs
// between steps). The loops alternate in rounds and report their median
// round, so a slow patch of machine time hits neither systematically.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <sstream>

#include "apps/heft/commands.h"
#include "heft/common/error.h"
#include "heft/common/text_proto.h"
#include "heft/common/thread_pool.h"
#include "heft/motion/builtin_clips.h"
#include "apps/heft/joint_pd.h"
#include "heft/robot/robot_state.h"
#include "heft/sim/env_config.h"
#include "heft/sim/action_map.h"
#include "heft/sim/vector_env.h"

namespace heft::cli {
namespace {

using Clock = std::chrono::steady_clock;

// Runs `block` (which advances `steps_per_block` control steps) for about
// `seconds` and returns control steps per second.
template <typename Block>
double Rate(double seconds, long long steps_per_block, Block&& block) {
  long long total = 0;
  const auto start = Clock::now();
  double elapsed = 0;
  while (elapsed < seconds) {
    block();
    total += steps_per_block;
    elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  }
  return static_cast<double>(total) / elapsed;
}

// Bare physics: one mjData per env, PD to the init pose (standby gains,
// implicit damping as the env applies it), mj_step x substeps. Nothing else.
class BareLoop {
 public:
  BareLoop(const RobotModel& robot, const config::EnvConfig& config, int threads, int envs_per_thread)
      : robot_(robot), n_(threads * envs_per_thread), substeps_(SubstepsPerControlStep(config)), pool_(threads) {
    model_ = mj_copyModel(nullptr, robot.model());
    model_->opt.timestep = config.physics_dt();
    ApplyPhysicsConfig(config.physics(), model_);
    pd_ = std::make_unique<JointPd>(robot, config.pd().gain_set() == config::PdConfig::STANDBY,
                                    config.pd().implicit_damping(), model_);
    const Clip stand = MakeStandingClip(robot, 1.0);
    const FrameView f = ClipFrame(stand, 0);
    for (int i = 0; i < n_; ++i) {
      mjData* d = mj_makeData(model_);
      WriteRobotQpos(robot, f.root_pos, f.root_quat, f.joint_pos, d);
      mj_forward(model_, d);
      datas_.push_back(d);
    }
  }
  ~BareLoop() {
    for (mjData* d : datas_) mj_deleteData(d);
    mj_deleteModel(model_);
  }

  double Measure(double seconds) {
    return Rate(seconds, 25LL * n_, [&] { Run(25); });
  }
  void Run(int control_steps) {
    for (int t = 0; t < control_steps; ++t) ControlStep();
  }

 private:
  void ControlStep() {
    pool_.ParallelFor(n_, [&](size_t begin, size_t end, int) {
      for (size_t i = begin; i < end; ++i) {
        mjData* d = datas_[i];
        for (int t = 0; t < substeps_; ++t) {
          pd_->Apply(robot_.init_pos().data(), d);
          mj_step(model_, d);
        }
      }
    });
  }

  const RobotModel& robot_;
  const int n_, substeps_;
  ThreadPool pool_;
  mjModel* model_ = nullptr;
  std::unique_ptr<JointPd> pd_;
  std::vector<mjData*> datas_;
};

std::shared_ptr<const MotionSet> StandingOnly(const RobotModel& robot, double seconds) {
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(robot, seconds)));
  return motions;
}

// The standing clip of the row with training's resets (s).
constexpr double kResetClipSeconds = 10.0;
// Control steps each loop runs before it is timed: longer than the L7's
// settling after a reset (about 60 steps), which both loops start with.
constexpr int kWarmupSteps = 100;

// How the env's episodes start.
enum class Episodes {
  // Every env at the first frame of a standing clip the run does not reach
  // the end of, with the episode limit at the clip's length: no reset
  // inside the run.
  kNoResets,
  // Every env at a uniform frame of a kResetClipSeconds clip, as training
  // samples them: episodes time out and reset inside the run.
  kTrainingResets,
};

config::EnvConfig BenchEnvConfig(config::EnvConfig config, int threads, int envs_per_thread, Episodes episodes,
                                 const MotionSet& motions) {
  config.set_num_threads(threads);
  config.set_num_envs(threads * envs_per_thread);
  // The episode limit must not end the long clip's episodes either (it
  // replaces a --set termination.max_episode_s for this row).
  if (episodes == Episodes::kNoResets) {
    config.mutable_termination()->set_max_episode_s(motions[0].clean->duration_s());
  }
  return config;
}

// The batched env with the same hold: a = (q_init - default) / scale.
class EnvLoop {
 public:
  EnvLoop(std::shared_ptr<const RobotModel> robot, const config::EnvConfig& config, int threads,
          int envs_per_thread, Episodes episodes, std::shared_ptr<const MotionSet> motions)
      : env_(BenchEnvConfig(config, threads, envs_per_thread, episodes, *motions), robot, motions) {
    if (episodes == Episodes::kNoResets) {
      for (int i = 0; i < env_.num_envs(); ++i) env_.ResetEnv(i, 0, 0);
    } else {
      env_.Reset();
    }
    const int nq = robot->num_joints();
    actions_.resize(static_cast<size_t>(env_.num_envs()) * nq);
    for (int i = 0; i < env_.num_envs(); ++i) {
      for (int j = 0; j < nq; ++j) {
        actions_[i * nq + j] = static_cast<float>(
            ActionForJointTarget(env_.shared().config.action(), *robot, j, robot->init_pos()[j], robot->init_pos().data()));
      }
    }
  }
  double Measure(double seconds) {
    return Rate(seconds, 25LL * env_.num_envs(), [&] { Run(25); });
  }
  void Run(int steps) {
    for (int t = 0; t < steps; ++t) {
      env_.Step(actions_.data());
      for (int i = 0; i < env_.num_envs(); ++i) resets_ += env_.terminated()[i] || env_.truncated()[i];
    }
  }
  // Episodes that ended (and were reset) since construction, warm-up
  // included.
  long long resets() const { return resets_; }

 private:
  VectorEnv env_;
  std::vector<float> actions_;
  long long resets_ = 0;
};

}  // namespace

int BenchSim(const BenchSimOptions& options) {
  if (options.envs_per_thread < 1) ThrowError("--envs-per-thread {}: expected >= 1", options.envs_per_thread);
  if (!(options.seconds > 0) || options.seconds > 600) {
    ThrowError("--seconds {}: expected (0, 600]", options.seconds);
  }
  auto robot = RobotModel::Load(RobotSpecPath(options.robot));
  config::EnvConfig config = EnvConfigFor(options.robot, *robot);
  config.mutable_pd()->set_gain_set(config::PdConfig::STANDBY);
  config.mutable_randomization()->set_enabled(false);
  for (const auto& o : options.overrides) ApplyTextProtoOverride(o, &config);
  ValidateEnvConfig(config, "--set");
  const auto layouts = BuildObsLayouts(config, robot->num_joints(), robot->num_keypoints());
  const int rounds = 5;
  std::printf("bench sim: robot %s, %d substeps of %.3f s, %d envs/thread, obs student %d teacher %d privileged %d "
              "critic %d; %d alternating rounds of %.2f s, median kept\n",
              robot->name().c_str(), SubstepsPerControlStep(config), config.physics_dt(), options.envs_per_thread,
              layouts.student.dim(), layouts.teacher.dim(), layouts.privileged.dim(), layouts.critic.dim(), rounds,
              options.seconds / rounds);
  // The long clip: more simulated time than any env steps in the run. A
  // thread steps at most 20,000 control steps per wall-clock second (about
  // 4x the fastest bare rate measured), shared by its envs; twice the timed
  // seconds for margin, and 60 s more for the warm-up and each round's
  // last block. Built once, shared by both thread counts. Capped at one
  // hour of frames (--envs-per-thread 1 with a long --seconds would ask
  // for more: long_clip_resets then says whether it ran out).
  const double max_steps_per_env_per_wall_s = 20000.0 / options.envs_per_thread;
  const double clip_seconds =
      std::min(3600.0, 60.0 + max_steps_per_env_per_wall_s * config.control_dt() * 2.0 * options.seconds);
  const auto long_clip = StandingOnly(*robot, clip_seconds);
  const auto reset_clip = StandingOnly(*robot, kResetClipSeconds);
  std::ostringstream kv;
  kv << "robot=" << robot->name();
  double ratio_min = 1e9;
  long long long_clip_resets = 0;
  for (int threads : {1, 2}) {
    BareLoop bare(*robot, config, threads, options.envs_per_thread);
    EnvLoop env(robot, config, threads, options.envs_per_thread, Episodes::kNoResets, long_clip);
    EnvLoop with_resets(robot, config, threads, options.envs_per_thread, Episodes::kTrainingResets, reset_clip);
    bare.Run(kWarmupSteps);
    env.Run(kWarmupSteps);
    with_resets.Run(kWarmupSteps);
    std::vector<double> bare_rates, env_rates, with_resets_rates;
    for (int r = 0; r < rounds; ++r) {
      bare_rates.push_back(bare.Measure(options.seconds / rounds));
      env_rates.push_back(env.Measure(options.seconds / rounds));
      with_resets_rates.push_back(with_resets.Measure(options.seconds / rounds));
    }
    for (auto* v : {&bare_rates, &env_rates, &with_resets_rates}) std::sort(v->begin(), v->end());
    const double median_bare = bare_rates[rounds / 2], median_env = env_rates[rounds / 2];
    const double median_with_resets = with_resets_rates[rounds / 2];
    const double ratio = median_env / median_bare, ratio_with_resets = median_with_resets / median_bare;
    ratio_min = std::min(ratio_min, ratio);
    long_clip_resets += env.resets();
    std::printf("threads=%d  bare mj_step x%d: %8.0f control steps/s   vector env: %8.0f control steps/s   ratio %.3f"
                "   (with training's resets: %8.0f, ratio %.3f; %lld episodes reset)\n",
                threads, SubstepsPerControlStep(config), median_bare, median_env, ratio, median_with_resets,
                ratio_with_resets, with_resets.resets());
    kv << " bare_" << threads << "t=" << static_cast<long long>(median_bare) << " env_" << threads
       << "t=" << static_cast<long long>(median_env) << " ratio_" << threads << "t=" << ratio
       << " ratio_with_resets_" << threads << "t=" << ratio_with_resets;
  }
  // Nonzero only if an env fell or outran the long clip: the ratio then
  // holds some settling after a reset.
  if (long_clip_resets > 0) {
    std::printf("note: %lld episodes of the long-clip env ended inside the run: its ratio holds their resets\n",
                long_clip_resets);
  }
  kv << " ratio=" << ratio_min << " long_clip_resets=" << long_clip_resets;
  std::printf("%s\n", kv.str().c_str());
  return 0;
}

}  // namespace heft::cli

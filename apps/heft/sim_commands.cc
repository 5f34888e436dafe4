// `heft demo` and `heft bench sim`.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "apps/heft/commands.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/common/thread_pool.h"
#include "heft/motion/builtin_clips.h"
#include "heft/robot/pd_controller.h"
#include "heft/robot/robot_state.h"
#include "heft/sim/env_config.h"
#include "heft/sim/vector_env.h"

namespace heft::cli {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

std::shared_ptr<MotionSet> BuiltinMotions(const RobotModel& robot) {
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(robot, 10.0)));
  motions->Add(std::make_shared<Clip>(MakeSquatSwayClip(robot, 10.0)));
  return motions;
}

// Bare physics: mj_step x substeps on the same model with the same PD hold of
// the init pose
// (standby gains, implicit damping as the env uses it), one mjData per env,
// nothing else: no observations, rewards, payload or resets.
double BareStepsPerSecond(const RobotModel& robot, const config::EnvConfig& config, int num_threads,
                          int envs_per_thread, double seconds) {
  const int n = num_threads * envs_per_thread;
  const int substeps = SubstepsPerControlStep(config);
  const int nq = robot.num_joints();
  const bool standby = config.pd().gain_set() == config::PdConfig::STANDBY;
  const bool implicit = config.pd().implicit_damping();
  std::vector<double> kp(nq), kd(nq);
  mjModel* m = mj_copyModel(nullptr, robot.model());
  m->opt.timestep = config.physics_dt();
  for (int j = 0; j < nq; ++j) {
    kp[j] = robot.kp()[j] * (standby ? robot.spec().standby_kp_scale() : 1.0);
    kd[j] = robot.kd()[j] * (standby ? robot.spec().standby_kd_scale() : 1.0);
    if (implicit) m->dof_damping[robot.joint_dof_adr()[j]] += kd[j];
  }
  const Clip stand = MakeStandingClip(robot, 1.0);
  const FrameView f = ClipFrame(stand, 0);
  std::vector<mjData*> datas;
  for (int i = 0; i < n; ++i) {
    mjData* d = mj_makeData(m);
    WriteRobotQpos(robot, f.root_pos, f.root_quat, f.joint_pos, d);
    mj_forward(m, d);
    datas.push_back(d);
  }
  ThreadPool pool(num_threads);
  auto run_block = [&](int control_steps) {
    pool.ParallelFor(n, [&](size_t begin, size_t end, int) {
      for (size_t i = begin; i < end; ++i) {
        mjData* d = datas[i];
        for (int t = 0; t < control_steps * substeps; ++t) {
          for (int j = 0; j < nq; ++j) {
            const double qd = d->qvel[robot.joint_dof_adr()[j]];
            d->ctrl[robot.actuator_ids()[j]] = PdTorque(robot.init_pos()[j], d->qpos[robot.joint_qpos_adr()[j]],
                                                        qd, kp[j], kd[j], robot.torque_limit()[j]);
            if (implicit) d->qfrc_applied[robot.joint_dof_adr()[j]] = kd[j] * qd;
          }
          mj_step(m, d);
        }
      }
    });
  };
  run_block(20);  // warm-up
  long long total = 0;
  const auto start = Clock::now();
  double elapsed = 0;
  while (elapsed < seconds) {
    run_block(25);
    total += 25LL * n;
    elapsed = Seconds(start, Clock::now());
  }
  for (mjData* d : datas) mj_deleteData(d);
  mj_deleteModel(m);
  return static_cast<double>(total) / elapsed;
}

double EnvStepsPerSecond(const RobotModel& robot, std::shared_ptr<const RobotModel> robot_ptr,
                         config::EnvConfig config, int num_threads, int envs_per_thread, double seconds) {
  config.set_num_threads(num_threads);
  config.set_num_envs(num_threads * envs_per_thread);
  VectorEnv env(config, robot_ptr, BuiltinMotions(robot));
  env.Reset();
  const int nq = robot.num_joints();
  // Hold the init pose, as the bare loop does: a = (q_init - default) / scale.
  std::vector<float> actions(static_cast<size_t>(env.num_envs()) * nq, 0.0f);
  for (int i = 0; i < env.num_envs(); ++i) {
    for (int j = 0; j < nq; ++j) {
      actions[i * nq + j] = static_cast<float>((robot.init_pos()[j] - robot.default_pos()[j]) / robot.action_scale()[j]);
    }
  }
  for (int t = 0; t < 20; ++t) env.Step(actions.data());
  long long total = 0;
  const auto start = Clock::now();
  double elapsed = 0;
  while (elapsed < seconds) {
    for (int t = 0; t < 25; ++t) env.Step(actions.data());
    total += 25LL * env.num_envs();
    elapsed = Seconds(start, Clock::now());
  }
  return static_cast<double>(total) / elapsed;
}

// configs/env/<robot>_tracking.textproto when it exists, else the defaults
// for the robot spec.
config::EnvConfig EnvConfigFor(const std::string& robot_name, const RobotModel& robot) {
  const std::string path = SourcePath("configs/env/" + robot_name + "_tracking.textproto");
  if (robot_name.find('/') == std::string::npos && std::filesystem::exists(path)) {
    config::EnvConfig c = LoadEnvConfig(path);
    c.set_robot(robot.spec_path());
    return c;
  }
  return DefaultEnvConfig(robot.spec_path());
}

}  // namespace

std::string RobotSpecPath(const std::string& name) {
  if (name.find('/') != std::string::npos || name.find(".textproto") != std::string::npos) return name;
  const std::string path = SourcePath("configs/robots/" + name + ".textproto");
  if (!std::filesystem::exists(path)) {
    ThrowError("--robot '{}': no RobotSpec at {} (expected g1, l7 or a .textproto path)", name, path);
  }
  return path;
}

int BenchSim(const BenchSimOptions& options) {
  if (options.envs_per_thread < 1) ThrowError("--envs-per-thread {}: expected >= 1", options.envs_per_thread);
  if (!(options.seconds > 0)) ThrowError("--seconds {}: expected > 0", options.seconds);
  auto robot = RobotModel::Load(RobotSpecPath(options.robot));
  config::EnvConfig config = EnvConfigFor(options.robot, *robot);
  // A policy-free robot holds its pose with the standby gains, so the env
  // and the bare loop simulate the same standing contact state.
  config.mutable_pd()->set_gain_set(config::PdConfig::STANDBY);
  for (const auto& o : options.overrides) ApplyTextProtoOverride(o, &config);
  ValidateEnvConfig(config, "--set");
  std::printf("bench sim: robot %s, %d joints, %d substeps of %.3f s, %d envs/thread, student obs %d, "
              "teacher obs %d, privileged %d, critic %d\n",
              robot->name().c_str(), robot->num_joints(), SubstepsPerControlStep(config), config.physics_dt(),
              options.envs_per_thread, BuildObsLayouts(config, robot->num_joints(), robot->num_keypoints()).student.dim(),
              BuildObsLayouts(config, robot->num_joints(), robot->num_keypoints()).teacher.dim(),
              BuildObsLayouts(config, robot->num_joints(), robot->num_keypoints()).privileged.dim(),
              BuildObsLayouts(config, robot->num_joints(), robot->num_keypoints()).critic.dim());
  double ratio_min = 1e9;
  std::ostringstream kv;
  kv << "robot=" << robot->name();
  for (int threads : {1, 2}) {
    const double bare = BareStepsPerSecond(*robot, config, threads, options.envs_per_thread, options.seconds);
    const double env = EnvStepsPerSecond(*robot, robot, config, threads, options.envs_per_thread, options.seconds);
    const double ratio = env / bare;
    ratio_min = std::min(ratio_min, ratio);
    std::printf("threads=%d  bare mj_step x%d: %9.0f control steps/s   vector env: %9.0f control steps/s   ratio %.3f\n",
                threads, SubstepsPerControlStep(config), bare, env, ratio);
    kv << " bare_" << threads << "t=" << static_cast<long long>(bare) << " env_" << threads
       << "t=" << static_cast<long long>(env) << " ratio_" << threads << "t=" << ratio;
  }
  kv << " ratio=" << ratio_min;
  std::printf("%s\n", kv.str().c_str());
  return 0;
}

int SimDemo(const SimDemoOptions& options) {
  std::stringstream list(options.robots);
  std::string name;
  const auto& names = RewardTermNames();
  while (std::getline(list, name, ',')) {
    auto robot = RobotModel::Load(RobotSpecPath(name));
    config::EnvConfig config = EnvConfigFor(name, *robot);
    config.set_num_envs(1);
    config.mutable_randomization()->set_enabled(false);
    config.mutable_observation_noise()->set_enabled(false);
    config.mutable_payload()->set_enabled(false);
    // No policy yet: stand-mode gains and a scripted reference follower.
    config.mutable_pd()->set_gain_set(config::PdConfig::STANDBY);
    auto motions = BuiltinMotions(*robot);
    auto shared = EnvShared::Create(config, robot, motions);
    const auto& layouts = shared->layouts;
    std::printf("== %s: %d joints, %.2f kg, student obs %d, teacher obs %d, privileged %d, critic %d\n",
                robot->name().c_str(), robot->num_joints(), robot->total_mass(), layouts.student.dim(),
                layouts.teacher.dim(), layouts.privileged.dim(), layouts.critic.dim());
    std::vector<float> student(layouts.student.dim()), teacher(layouts.teacher.dim()),
        privileged(layouts.privileged.dim()), critic(layouts.critic.dim()), terms(kNumRewardTerms);
    float reward = 0;
    uint8_t terminated = 0, truncated = 0;
    EnvOutputs out{student.data(), teacher.data(), privileged.data(), critic.data(),
                   &reward,        terms.data(),   &terminated,       &truncated};
    TrackingEnv env(shared, 0);
    const int nq = robot->num_joints();
    for (size_t m = 0; m < motions->size(); ++m) {
      env.Reset(static_cast<int>(m), 0, out);
      const Clip& clip = *(*motions)[m].raw;
      std::vector<float> actions(nq, 0.0f);
      const int steps = static_cast<int>(options.seconds / config.control_dt());
      std::vector<double> sums(kNumRewardTerms, 0.0);
      int falls = 0;
      for (int t = 0; t < steps; ++t) {
        // Target the next reference frame's joints: a = (q_ref - default) / scale.
        const FrameView f = ClipFrame(clip, env.frame() + 1);
        for (int j = 0; j < nq; ++j) {
          actions[j] = static_cast<float>((f.joint_pos[j] - robot->default_pos()[j]) / robot->action_scale()[j]);
        }
        env.Step(actions.data(), out);
        for (int k = 0; k < kNumRewardTerms; ++k) sums[k] += terms[k];
        if (terminated) ++falls;
        if (terminated || truncated) env.Reset(static_cast<int>(m), 0, out);
      }
      std::printf("-- clip %-10s %d steps (%.1f s), %d early terminations; mean weighted reward per term:\n",
                  (*motions)[m].name.c_str(), steps, steps * config.control_dt(), falls);
      for (int k = 0; k < kNumRewardTerms; ++k) std::printf("   %-28s %9.4f\n", names[k].c_str(), sums[k] / steps);
    }
  }
  return 0;
}

}  // namespace heft::cli

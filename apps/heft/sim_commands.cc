// `heft demo` and the shared helpers of the sim commands.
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
#include "heft/sim/action_map.h"
#include "heft/motion/builtin_clips.h"
#include "heft/robot/pd_controller.h"
#include "heft/robot/robot_state.h"
#include "heft/sim/env_config.h"
#include "heft/sim/vector_env.h"

namespace heft::cli {

std::shared_ptr<MotionSet> BuiltinMotions(const RobotModel& robot) {
  auto motions = std::make_shared<MotionSet>();
  motions->Add(std::make_shared<Clip>(MakeStandingClip(robot, 10.0)));
  motions->Add(std::make_shared<Clip>(MakeSquatSwayClip(robot, 10.0)));
  return motions;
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

std::string RobotSpecPath(const std::string& name) {
  if (name.find('/') != std::string::npos || name.find(".textproto") != std::string::npos) return name;
  const std::string path = SourcePath("configs/robots/" + name + ".textproto");
  if (!std::filesystem::exists(path)) {
    ThrowError("--robot '{}': no RobotSpec at {} (expected g1, l7 or a .textproto path)", name, path);
  }
  return path;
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
        // Target the next reference frame's joints: a = (q_ref - offset) / scale.
        const FrameView f = ClipFrame(clip, env.frame() + 1);
        const double* q_now = ClipFrame(clip, env.frame()).joint_pos;
        for (int j = 0; j < nq; ++j) {
          actions[j] = static_cast<float>(ActionForJointTarget(config.action(), *robot, j, f.joint_pos[j], q_now));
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

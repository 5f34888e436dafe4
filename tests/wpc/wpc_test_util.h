// Shared fixtures for the WPC tests: the G1 robot, built-in experts and
// small clips whose windows differ in the load the expert survives.
#pragma once

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "heft/common/paths.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/clip_kinematics.h"
#include "heft/sim/env_config.h"
#include "heft/wpc/window_search.h"
#include "tests/sim/sim_test_util.h"

namespace heft::testing {

// The shipped G1 env as the built-in experts' training env, with STANDBY
// gains: HEFT's policy gains cannot hold a free-standing robot without a
// trained policy, so these experts would fail every window at every load.
inline config::EnvConfig TestExpertEnvConfig() {
  auto c = LoadEnvConfig(SourcePath("configs/env/g1_tracking.textproto"));
  c.mutable_pd()->set_gain_set(config::PdConfig::STANDBY);
  return c;
}

// Seven candidates, as in the paper's 30:0:5, over the range these experts
// can carry.
inline SearchSettings TestSettings() {
  SearchSettings s;
  s.grid_kg = ParseLoadGrid("12:0:2");
  return s;
}

// Standing, with both shoulders pitched by pitch_rad[k] in window k (5 s
// each; negative reaches forward), blended over the window's first second.
// The further the arms reach, the larger the tipping moment of a wrist
// load, and moving them under load costs more; straight forward (-1.6) the
// reference-pose expert falls even unloaded.
inline Clip ReachClip(const RobotModel& robot, const std::vector<double>& pitch_rad) {
  const int windows = static_cast<int>(pitch_rad.size());
  Clip clip = MakeStandingClip(robot, 5.0 * windows);
  clip.name = "reach";
  const int nj = robot.num_joints();
  for (int f = 0; f < clip.num_frames; ++f) {
    const int k = std::min(f / 250, windows - 1);
    const double from = k > 0 ? pitch_rad[k - 1] : pitch_rad[0];
    const double u = std::min(1.0, (f - 250.0 * k) / 50.0);
    const double pitch = from + (pitch_rad[k] - from) * 0.5 * (1.0 - std::cos(3.14159265358979 * u));
    for (int j = 0; j < nj; ++j) {
      if (robot.joint_names()[j].find("shoulder_pitch") != std::string::npos) {
        clip.joint_pos[static_cast<size_t>(f) * nj + j] += pitch;
      }
    }
  }
  ComputeClipKinematics(robot, &clip);
  return clip;
}

// Standing 12 s (two full windows and a 2 s one that ends at the clip's
// end), and a 20 s reach with windows at -0.4, 0, -0.8 and -1.6 rad: with
// the reference-pose expert and TestSettings(), four different caps from
// the grid's top (12 kg) down to 0.
inline std::shared_ptr<MotionSet> TestMotions(const RobotModel& robot) {
  auto m = std::make_shared<MotionSet>();
  m->Add(std::make_shared<Clip>(MakeStandingClip(robot, 12.0)));
  m->Add(std::make_shared<Clip>(ReachClip(robot, {-0.4, 0.0, -0.8, -1.6})));
  return m;
}

}  // namespace heft::testing

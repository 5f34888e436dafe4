#include "heft/motion/builtin_clips.h"

#include <algorithm>
#include <cmath>

#include "heft/common/math.h"
#include "heft/motion/clip_kinematics.h"
#include "heft/robot/robot_state.h"

namespace heft {
namespace {

constexpr double kPi = 3.14159265358979323846;

bool Contains(const std::string& s, const char* part) { return s.find(part) != std::string::npos; }

Clip NewClip(const RobotModel& robot, const std::string& name, double seconds, double fps) {
  Clip clip;
  clip.name = name;
  clip.fps = fps;
  clip.joint_names = robot.joint_names();
  clip.body_names = robot.keypoint_names();
  clip.Allocate(std::max(2, static_cast<int>(std::lround(seconds * fps)) + 1));
  return clip;
}

// Lowest foot-keypoint height with the root at the origin, upright.
double LowestFootHeight(const RobotModel& robot, const double* joint_pos, mjData* d) {
  const double origin[3] = {0, 0, 0};
  const double identity[4] = {1, 0, 0, 0};
  WriteRobotQpos(robot, origin, identity, joint_pos, d);
  mj_kinematics(robot.model(), d);
  double lowest = 1e9;
  for (int b : robot.foot_body_ids()) lowest = std::min(lowest, d->xpos[3 * b + 2]);
  return lowest;
}

}  // namespace

Clip MakeStandingClip(const RobotModel& robot, double seconds, double fps) {
  Clip clip = NewClip(robot, "standing", seconds, fps);
  const int nj = robot.num_joints();
  for (int f = 0; f < clip.num_frames; ++f) {
    clip.root_pos[3 * f + 2] = robot.spec().standing_root_height_m();
    for (int j = 0; j < nj; ++j) clip.joint_pos[f * nj + j] = robot.init_pos()[j];
  }
  ComputeClipKinematics(robot, &clip);
  return clip;
}

Clip MakeSquatSwayClip(const RobotModel& robot, double seconds, double squat_rad, double fps) {
  Clip clip = NewClip(robot, "squat_sway", seconds, fps);
  const int nj = robot.num_joints();
  const auto& names = robot.joint_names();
  // Positive knee angles flex the knee on both G1 and L7 (L7's negative init
  // knee is relative to its built-in 60 degree bend), so one sign fits both.
  const double knee_sign = 1.0;
  mjData* d = mj_makeData(robot.model());
  const double stand_foot = LowestFootHeight(robot, robot.init_pos().data(), d);
  std::vector<double> q(nj);
  for (int f = 0; f < clip.num_frames; ++f) {
    const double t = f / fps;
    // Squat depth in [0, 1], starting and ending at standing.
    const double s = 0.5 * (1.0 - std::cos(2.0 * kPi * t / 4.0));
    const double swing = std::sin(2.0 * kPi * t / 2.0);
    for (int j = 0; j < nj; ++j) {
      const std::string& n = names[j];
      const double side = Contains(n, "left") ? 1.0 : -1.0;
      double v = robot.init_pos()[j];
      // Flat-foot squat: hip and ankle pitch each take -delta, knee +2 delta
      // (in the knee-flexion sign).
      if (Contains(n, "hip_pitch")) v -= knee_sign * squat_rad * s;
      if (Contains(n, "knee")) v += knee_sign * 2.0 * squat_rad * s;
      if (Contains(n, "ankle_pitch")) v -= knee_sign * squat_rad * s;
      if (Contains(n, "shoulder_pitch")) v += 0.4 * side * swing;
      if (Contains(n, "waist_yaw")) v += 0.3 * swing;
      // Stay inside the 90% soft limits the reward table penalizes.
      const double lo = robot.joint_lower()[j], hi = robot.joint_upper()[j], margin = 0.05 * (hi - lo);
      q[j] = Clamp(v, lo + margin, hi - margin);
    }
    const double foot = LowestFootHeight(robot, q.data(), d);
    clip.root_pos[3 * f + 2] = robot.spec().standing_root_height_m() + (stand_foot - foot);
    std::copy(q.begin(), q.end(), clip.joint_pos.begin() + f * nj);
  }
  mj_deleteData(d);
  ComputeClipKinematics(robot, &clip);
  return clip;
}

}  // namespace heft

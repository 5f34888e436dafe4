#include "heft/motion/vr_artifacts.h"

#include <algorithm>
#include <cmath>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/common/rng.h"
#include "heft/motion/clip_kinematics.h"

namespace heft {
namespace {

constexpr double kPi = 3.14159265358979323846;

// One random stream per artifact, so that switching one artifact off does
// not change the others.
enum Stream : uint64_t { kDrift = 1, kBodyBias, kEndEffector, kJitter, kDropout };

void CheckConfig(const config::VrArtifactConfig& c) {
  auto nonnegative = [](const char* field, double v) {
    if (!(v >= 0.0) || !std::isfinite(v)) ThrowError("VrArtifactConfig field {}: {} (must be >= 0)", field, v);
  };
  nonnegative("drift_xy_m_per_sqrt_s", c.drift_xy_m_per_sqrt_s());
  nonnegative("drift_yaw_rad_per_sqrt_s", c.drift_yaw_rad_per_sqrt_s());
  nonnegative("drift_bias_mps", c.drift_bias_mps());
  nonnegative("latency_frames", c.latency_frames());
  nonnegative("body_bias_rad", c.body_bias_rad());
  nonnegative("end_effector_offset_rad", c.end_effector_offset_rad());
  nonnegative("jitter_root_m", c.jitter_root_m());
  nonnegative("jitter_joint_rad", c.jitter_joint_rad());
  nonnegative("dropout_max_frames", c.dropout_max_frames());
  if (!(c.dropout_probability() >= 0.0 && c.dropout_probability() <= 1.0)) {
    ThrowError("VrArtifactConfig field dropout_probability: {} (must be in [0, 1])", c.dropout_probability());
  }
  if (c.dropout_probability() > 0.0 && c.dropout_max_frames() < 1) {
    ThrowError("VrArtifactConfig field dropout_max_frames: {} (must be >= 1 when dropout_probability > 0)",
               c.dropout_max_frames());
  }
}

// Shoulder and elbow joints (L7 names its upper-arm yaw "arm_yaw").
bool IsArmJoint(const std::string& name) {
  return name.find("shoulder") != std::string::npos || name.find("elbow") != std::string::npos ||
         name.find("arm_yaw") != std::string::npos;
}

}  // namespace

Clip SimulateVrArtifacts(const RobotModel& robot, const Clip& clean, const config::VrArtifactConfig& config,
                         uint64_t seed) {
  CheckConfig(config);
  clean.Validate();
  const int nj = robot.num_joints();
  if (clean.num_joints() != nj) {
    ThrowError("clip '{}': {} joints, robot {} has {}", clean.name, clean.num_joints(), robot.name(), nj);
  }
  const int t = clean.num_frames;
  const double dt = 1.0 / clean.fps;
  const auto& lower = robot.joint_lower();
  const auto& upper = robot.joint_upper();

  Clip raw;
  raw.name = clean.name + "_raw";
  raw.fps = clean.fps;
  raw.joint_names = clean.joint_names;
  raw.body_names = clean.body_names;
  raw.Allocate(t);

  // Latency: raw frame f shows clean frame f - latency (clamped to frame 0).
  for (int f = 0; f < t; ++f) {
    const int src = std::max(0, f - config.latency_frames());
    std::copy_n(&clean.root_pos[3 * src], 3, &raw.root_pos[3 * f]);
    std::copy_n(&clean.root_quat[4 * src], 4, &raw.root_quat[4 * f]);
    std::copy_n(&clean.joint_pos[src * nj], nj, &raw.joint_pos[f * nj]);
  }

  // End-effector offsets: constant offsets on the shoulder and elbow joints.
  if (config.end_effector_offset_rad() > 0.0) {
    Rng rng(seed, kEndEffector);
    const double max = config.end_effector_offset_rad();
    for (int j = 0; j < nj; ++j) {
      if (!IsArmJoint(robot.joint_names()[j])) continue;
      const double offset = rng.Uniform(-max, max);
      for (int f = 0; f < t; ++f) {
        double& q = raw.joint_pos[f * nj + j];
        q = Clamp(q + offset, lower[j], upper[j]);
      }
    }
  }

  // Body-frame orientation bias: a constant roll/pitch of the root.
  if (config.body_bias_rad() > 0.0) {
    Rng rng(seed, kBodyBias);
    const double roll = rng.Uniform(-config.body_bias_rad(), config.body_bias_rad());
    const double pitch = rng.Uniform(-config.body_bias_rad(), config.body_bias_rad());
    const Quat bias(Eigen::AngleAxisd(pitch, Vec3::UnitY()) * Eigen::AngleAxisd(roll, Vec3::UnitX()));
    for (int f = 0; f < t; ++f) {
      QuatToWxyz((QuatFromWxyz(&raw.root_quat[4 * f]) * bias).normalized(), &raw.root_quat[4 * f]);
    }
  }

  // Global drift: a random walk in xy and yaw plus a constant velocity bias,
  // applied to the whole body as a rotation about the start root position
  // followed by a translation: p' = p0 + Rz(yaw_f) (p - p0) + d_f.
  if (config.drift_xy_m_per_sqrt_s() > 0.0 || config.drift_yaw_rad_per_sqrt_s() > 0.0 ||
      config.drift_bias_mps() > 0.0) {
    Rng rng(seed, kDrift);
    const double heading = rng.Uniform(-kPi, kPi);
    const double bias_x = config.drift_bias_mps() * std::cos(heading);
    const double bias_y = config.drift_bias_mps() * std::sin(heading);
    const double step_xy = config.drift_xy_m_per_sqrt_s() * std::sqrt(dt);
    const double step_yaw = config.drift_yaw_rad_per_sqrt_s() * std::sqrt(dt);
    const double p0x = raw.root_pos[0], p0y = raw.root_pos[1];
    double dx = 0.0, dy = 0.0, yaw = 0.0;
    for (int f = 1; f < t; ++f) {
      dx += step_xy * rng.Normal() + bias_x * dt;
      dy += step_xy * rng.Normal() + bias_y * dt;
      yaw += step_yaw * rng.Normal();
      double* p = &raw.root_pos[3 * f];
      const double c = std::cos(yaw), s = std::sin(yaw);
      const double rx = p[0] - p0x, ry = p[1] - p0y;
      p[0] = p0x + c * rx - s * ry + dx;
      p[1] = p0y + s * rx + c * ry + dy;
      QuatToWxyz((YawQuat(yaw) * QuatFromWxyz(&raw.root_quat[4 * f])).normalized(), &raw.root_quat[4 * f]);
    }
  }

  // Jitter: white Gaussian noise on the root position and the joints.
  if (config.jitter_root_m() > 0.0 || config.jitter_joint_rad() > 0.0) {
    Rng rng(seed, kJitter);
    for (int f = 0; f < t; ++f) {
      for (int i = 0; i < 3; ++i) raw.root_pos[3 * f + i] += config.jitter_root_m() * rng.Normal();
      for (int j = 0; j < nj; ++j) {
        double& q = raw.joint_pos[f * nj + j];
        q = Clamp(q + config.jitter_joint_rad() * rng.Normal(), lower[j], upper[j]);
      }
    }
  }

  // Dropouts: with probability p per frame, hold the previous raw frame for
  // 1..dropout_max_frames frames.
  if (config.dropout_probability() > 0.0) {
    Rng rng(seed, kDropout);
    for (int f = 1; f < t;) {
      if (rng.Uniform() >= config.dropout_probability()) {
        ++f;
        continue;
      }
      const int span = 1 + static_cast<int>(rng.UniformInt(config.dropout_max_frames()));
      for (int k = f; k < std::min(t, f + span); ++k) {
        std::copy_n(&raw.root_pos[3 * (f - 1)], 3, &raw.root_pos[3 * k]);
        std::copy_n(&raw.root_quat[4 * (f - 1)], 4, &raw.root_quat[4 * k]);
        std::copy_n(&raw.joint_pos[(f - 1) * nj], nj, &raw.joint_pos[k * nj]);
      }
      f += span;
    }
  }

  ComputeClipKinematics(robot, &raw);
  return raw;
}

}  // namespace heft

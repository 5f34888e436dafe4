#include "heft/motion/reconstruction.h"

#include "heft/robot/geometry.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/motion/clip_kinematics.h"
#include "heft/robot/robot_state.h"

namespace heft {
namespace {

constexpr double kPi = 3.14159265358979323846;

double WrapAngle(double a) { return std::remainder(a, 2.0 * kPi); }

void CheckConfig(const config::ReconstructionConfig& c) {
  if (c.smoothing_window() < 1 || c.smoothing_window() % 2 == 0) {
    ThrowError("ReconstructionConfig field smoothing_window: {} (must be odd and >= 1)", c.smoothing_window());
  }
  if (!(c.contact_height_m() > 0.0)) {
    ThrowError("ReconstructionConfig field contact_height_m: {} (must be > 0)", c.contact_height_m());
  }
  if (!(c.contact_speed_mps() > 0.0)) {
    ThrowError("ReconstructionConfig field contact_speed_mps: {} (must be > 0)", c.contact_speed_mps());
  }
}

// Zero-phase moving average of `width` interleaved channels over frames,
// with the window shrunk symmetrically at the ends (end frames are kept).
void SmoothChannels(std::vector<double>* values, int frames, int width, int window) {
  const int half = window / 2;
  if (half == 0 || frames < 3) return;
  const std::vector<double> in = *values;
  for (int f = 0; f < frames; ++f) {
    const int h = std::min({half, f, frames - 1 - f});
    for (int c = 0; c < width; ++c) {
      double sum = 0.0;
      for (int k = f - h; k <= f + h; ++k) sum += in[k * width + c];
      (*values)[f * width + c] = sum / (2 * h + 1);
    }
  }
}

// Same for unit quaternions: the normalized mean of the window's
// quaternions, each taken in the hemisphere of the center one.
void SmoothQuats(std::vector<double>* quats, int frames, int window) {
  const int half = window / 2;
  if (half == 0 || frames < 3) return;
  const std::vector<double> in = *quats;
  for (int f = 0; f < frames; ++f) {
    const int h = std::min({half, f, frames - 1 - f});
    const Quat center = QuatFromWxyz(&in[4 * f]);
    Eigen::Vector4d sum = Eigen::Vector4d::Zero();
    for (int k = f - h; k <= f + h; ++k) {
      const Quat q = QuatFromWxyz(&in[4 * k]);
      sum += (q.dot(center) < 0 ? -1.0 : 1.0) * q.coeffs();
    }
    Quat mean;
    mean.coeffs() = sum.normalized();
    QuatToWxyz(mean, &(*quats)[4 * f]);
  }
}

// The smoothing step (b): root position, root orientation and joints.
void SmoothClip(Clip* clip, int window) {
  SmoothChannels(&clip->root_pos, clip->num_frames, 3, window);
  SmoothQuats(&clip->root_quat, clip->num_frames, window);
  SmoothChannels(&clip->joint_pos, clip->num_frames, clip->num_joints(), window);
}

// Per-frame stance candidates (left, right) in a clip whose horizontal foot
// motion is polluted by drift: drift is horizontal, so a foot counts as
// planted when it is near its lowest height and its vertical speed is low.
std::vector<uint8_t> StanceCandidates(const RobotModel& robot, const Clip& clip,
                                      const config::ReconstructionConfig& config, int erode) {
  const int t = clip.num_frames, nb = clip.num_bodies();
  std::vector<uint8_t> stance(2 * t, 0);
  for (int side = 0; side < 2; ++side) {
    const int k = robot.foot_keypoints()[side];
    double lowest = std::numeric_limits<double>::infinity();
    for (int f = 0; f < t; ++f) lowest = std::min(lowest, clip.body_pos[(f * nb + k) * 3 + 2]);
    for (int f = 0; f < t; ++f) {
      const double height = clip.body_pos[(f * nb + k) * 3 + 2] - lowest;
      const double vz = clip.body_lin_vel[(f * nb + k) * 3 + 2];
      stance[2 * f + side] = height < config.contact_height_m() && std::abs(vz) < config.contact_speed_mps();
    }
  }
  // Erode each stance interval by `erode` frames at both ends: a lifting or
  // landing foot is still low but already moving, and smoothing blurs the
  // edges. (An interval at the clip's start or end keeps that end.)
  std::vector<uint8_t> eroded(stance.size(), 0);
  for (int side = 0; side < 2; ++side) {
    for (int f = 0; f < t; ++f) {
      bool keep = true;
      for (int k = std::max(0, f - erode); keep && k <= std::min(t - 1, f + erode); ++k) keep = stance[2 * k + side];
      eroded[2 * f + side] = keep;
    }
  }
  return eroded;
}

// A planar rigid correction x' = R(yaw) x + c per frame.
struct PlanarCorrection {
  std::vector<double> yaw, cx, cy;
};

// Step (a): the drift correction anchored on stance feet. A planted foot
// does not move in the clean motion, so its frame-to-frame motion in the raw
// stream is drift: the correction keeps each anchor foot's corrected pose
// fixed while it stays planted, C_f(x_f) = C_{f-1}(x_{f-1}), with the yaw
// taken from the foot's yaw change. Within one stance phase this telescopes,
// so per-frame noise does not accumulate. The anchor set keeps the previous
// anchors while they stay planted (a landing foot may still slide); with no
// planted foot the correction is held.
PlanarCorrection EstimateDrift(const RobotModel& robot, const Clip& est, const std::vector<uint8_t>& stance) {
  const int t = est.num_frames, nb = est.num_bodies();
  PlanarCorrection c;
  c.yaw.assign(t, 0.0);
  c.cx.assign(t, 0.0);
  c.cy.assign(t, 0.0);
  bool anchored[2] = {false, false};
  for (int f = 1; f < t; ++f) {
    bool use[2];
    for (int s = 0; s < 2; ++s) use[s] = stance[2 * (f - 1) + s] && stance[2 * f + s];
    if ((use[0] && anchored[0]) || (use[1] && anchored[1])) {
      for (int s = 0; s < 2; ++s) use[s] = use[s] && anchored[s];
    }
    const int n = use[0] + use[1];
    if (n == 0) {
      c.yaw[f] = c.yaw[f - 1];
      c.cx[f] = c.cx[f - 1];
      c.cy[f] = c.cy[f - 1];
      anchored[0] = anchored[1] = false;
      continue;
    }
    double dyaw = 0.0;
    for (int s = 0; s < 2; ++s) {
      if (!use[s]) continue;
      const int k = robot.foot_keypoints()[s];
      const double y1 = Yaw(QuatFromWxyz(&est.body_quat[(f * nb + k) * 4]));
      const double y0 = Yaw(QuatFromWxyz(&est.body_quat[((f - 1) * nb + k) * 4]));
      dyaw += WrapAngle(y1 - y0) / n;
    }
    c.yaw[f] = c.yaw[f - 1] - dyaw;
    const double c0 = std::cos(c.yaw[f - 1]), s0 = std::sin(c.yaw[f - 1]);
    const double c1 = std::cos(c.yaw[f]), s1 = std::sin(c.yaw[f]);
    double cx = 0.0, cy = 0.0;
    for (int s = 0; s < 2; ++s) {
      if (!use[s]) continue;
      const int k = robot.foot_keypoints()[s];
      const double* x0 = &est.body_pos[((f - 1) * nb + k) * 3];
      const double* x1 = &est.body_pos[(f * nb + k) * 3];
      // c_f = C_{f-1}(x_{f-1}) - R(yaw_f) x_f
      cx += (c0 * x0[0] - s0 * x0[1] + c.cx[f - 1] - (c1 * x1[0] - s1 * x1[1])) / n;
      cy += (s0 * x0[0] + c0 * x0[1] + c.cy[f - 1] - (s1 * x1[0] + c1 * x1[1])) / n;
    }
    c.cx[f] = cx;
    c.cy[f] = cy;
    anchored[0] = use[0];
    anchored[1] = use[1];
  }
  return c;
}

// Lowest point of a foot body's collision geoms at the current kinematics.
double LowestFootPoint(const mjModel* m, const mjData* d, int body) { return LowestCollisionZ(m, d, body); }

// Step (c): shifts the root height so that the lowest point of the feet in
// contact touches the floor (z = 0). Frames without contact interpolate the
// shift linearly between their contact neighbours; the shift is smoothed.
void ApplyGroundConstraint(const RobotModel& robot, Clip* clip, int window) {
  const int t = clip->num_frames, nj = clip->num_joints();
  const mjModel* m = robot.model();
  mjData* d = mj_makeData(m);
  std::vector<double> shift(t, std::numeric_limits<double>::quiet_NaN());
  for (int f = 0; f < t; ++f) {
    if (!clip->foot_contact[2 * f] && !clip->foot_contact[2 * f + 1]) continue;
    WriteRobotQpos(robot, &clip->root_pos[3 * f], &clip->root_quat[4 * f], &clip->joint_pos[f * nj], d);
    mj_kinematics(m, d);
    double lowest = std::numeric_limits<double>::infinity();
    for (int s = 0; s < 2; ++s) {
      if (clip->foot_contact[2 * f + s]) lowest = std::min(lowest, LowestFootPoint(m, d, robot.foot_body_ids()[s]));
    }
    shift[f] = -lowest;
  }
  mj_deleteData(d);
  // Fill the gaps: hold before the first and after the last contact frame.
  int prev = -1;
  for (int f = 0; f <= t; ++f) {
    if (f < t && std::isnan(shift[f])) continue;
    if (prev < 0 && f == t) return;  // no contact anywhere: nothing to anchor to
    for (int k = prev + 1; k < f; ++k) {
      if (prev < 0) shift[k] = shift[f];
      else if (f == t) shift[k] = shift[prev];
      else shift[k] = shift[prev] + (shift[f] - shift[prev]) * (k - prev) / static_cast<double>(f - prev);
    }
    prev = f;
  }
  SmoothChannels(&shift, t, 1, window);
  for (int f = 0; f < t; ++f) clip->root_pos[3 * f + 2] += shift[f];
}

}  // namespace

Clip ReconstructClip(const RobotModel& robot, const Clip& raw, const config::ReconstructionConfig& config) {
  CheckConfig(config);
  raw.Validate();
  if (raw.num_joints() != robot.num_joints()) {
    ThrowError("clip '{}': {} joints, robot {} has {}", raw.name, raw.num_joints(), robot.name(), robot.num_joints());
  }
  const int t = raw.num_frames;
  ClipKinematicsOptions kinematics;
  kinematics.contact_height_m = config.contact_height_m();
  kinematics.contact_speed_mps = config.contact_speed_mps();

  Clip out = raw;
  const std::string suffix = "_raw";
  if (out.name.size() > suffix.size() && out.name.compare(out.name.size() - suffix.size(), suffix.size(), suffix) == 0) {
    out.name.resize(out.name.size() - suffix.size());
  } else {
    out.name += "_reconstructed";
  }

  // (a) Drift removal, estimated on a smoothed copy (less jitter in the
  // feet) and applied to the raw root trajectory.
  if (config.remove_drift()) {
    Clip est = raw;
    SmoothClip(&est, config.smoothing_window());
    ComputeClipKinematics(robot, &est, kinematics);
    const PlanarCorrection c = EstimateDrift(robot, est, StanceCandidates(robot, est, config, std::max(1, config.smoothing_window() / 2)));
    for (int f = 0; f < t; ++f) {
      double* p = &out.root_pos[3 * f];
      const double cs = std::cos(c.yaw[f]), sn = std::sin(c.yaw[f]);
      const double x = p[0], y = p[1];
      p[0] = cs * x - sn * y + c.cx[f];
      p[1] = sn * x + cs * y + c.cy[f];
      QuatToWxyz((YawQuat(c.yaw[f]) * QuatFromWxyz(&out.root_quat[4 * f])).normalized(), &out.root_quat[4 * f]);
    }
  }

  // (b) Zero-phase smoothing.
  SmoothClip(&out, config.smoothing_window());

  // (c) Ground constraint on the drift-free contact labels.
  ComputeClipKinematics(robot, &out, kinematics);
  if (config.ground_constraint()) {
    ApplyGroundConstraint(robot, &out, config.smoothing_window());
    ComputeClipKinematics(robot, &out, kinematics);
  }
  return out;
}

double FinalRootDrift(const Clip& clip, const Clip& reference) {
  if (clip.num_frames < 1 || reference.num_frames < 1) {
    ThrowError("FinalRootDrift: clips '{}' ({} frames) and '{}' ({} frames) need at least 1 frame", clip.name,
               clip.num_frames, reference.name, reference.num_frames);
  }
  auto displacement = [](const Clip& c, int axis) {
    return c.root_pos[3 * (c.num_frames - 1) + axis] - c.root_pos[axis];
  };
  return std::hypot(displacement(clip, 0) - displacement(reference, 0),
                    displacement(clip, 1) - displacement(reference, 1));
}

double Mpjpe(const Clip& clip, const Clip& reference) {
  if (clip.num_frames != reference.num_frames || clip.num_bodies() != reference.num_bodies() ||
      clip.num_frames < 1 || clip.num_bodies() < 1) {
    ThrowError("Mpjpe: clip '{}' has {} frames x {} bodies, reference '{}' has {} x {} (must match, non-empty)",
               clip.name, clip.num_frames, clip.num_bodies(), reference.name, reference.num_frames,
               reference.num_bodies());
  }
  const size_t n = static_cast<size_t>(clip.num_frames) * clip.num_bodies();
  double sum = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double* a = &clip.body_pos[3 * i];
    const double* b = &reference.body_pos[3 * i];
    sum += std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
  }
  return sum / static_cast<double>(n);
}

}  // namespace heft

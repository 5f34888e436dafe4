// Procedural motions on any RobotModel with the usual humanoid joint names.
//
// Every motion is designed as targets relative to the pelvis: the ankle
// anchors (ankle-pitch joint centres) and yaw of both feet, a pelvis tilt,
// and offsets of the upper-body joints from the init pose. A numerical leg
// IK turns the foot targets into hip pitch/roll/knee angles (hip yaw follows
// the foot yaw), and the ankles are solved so the soles stay level. The root
// then comes from the solved joints alone: each frame, forward kinematics
// with the root at the origin gives the stance foot's pose in the pelvis
// frame, and the root is placed (yaw and xy) so that foot keeps its world
// pose from the previous frame; the root height puts the lowest foot
// collision point on the floor. So stance feet cannot skate or sink, and
// speed and turn rate emerge from the footsteps.
//
// Walks and turns come from a footstep plan: a unicycle pelvis path at the
// requested body-frame velocity and turn rate (ramped in and out), feet
// placed under the hips at mid-stance, minimum-jerk swings with a lift, 20%
// double support, an inverted-pendulum bob and a lateral sway. (Foot
// targets plus IK rather than hand-shaped joint curves: the swing foot then
// lands exactly level with the stance foot, which keeps double support
// skate-free, and the stride needs no calibration against the speed.)
#include "heft/motion/procedural.h"

#include "heft/robot/geometry.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/common/rng.h"
#include "heft/motion/clip_kinematics.h"
#include "heft/robot/robot_state.h"

namespace heft {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kFps = 50.0;
// Joints stay inside [lo + m (hi - lo), hi - m (hi - lo)]: a little inside
// the central 90% the soft-limit penalty uses.
constexpr double kSoftMargin = 0.055;
// Fraction of the gait cycle each foot is in stance (0.5 = no double support).
constexpr double kStanceFraction = 0.6;
constexpr int kLeft = 0, kRight = 1;
// Motions in place hold the init pose this long at both ends (s).
constexpr double kRest = 0.25;

bool Has(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// 3 x^2 - 2 x^3 on clamp(x, 0, 1).
double SmoothStep(double x) {
  x = Clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}

// Minimum-jerk blend 10 x^3 - 15 x^4 + 6 x^5 (zero velocity and acceleration at the ends).
double MinJerk(double x) {
  x = Clamp(x, 0.0, 1.0);
  return x * x * x * (10.0 + x * (-15.0 + 6.0 * x));
}

// Swing lift profile 64 x^3 (1 - x)^3: peak 1 at x = 1/2, flat ends.
double LiftProfile(double x) {
  x = Clamp(x, 0.0, 1.0);
  const double y = x * (1.0 - x);
  return 64.0 * y * y * y;
}

double WrapAngle(double a) { return std::atan2(std::sin(a), std::cos(a)); }

Eigen::Vector2d Rot2(double yaw, const Eigen::Vector2d& v) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return {c * v.x() - s * v.y(), s * v.x() + c * v.y()};
}

// Quaternion of a forward pitch (rotation about +y; positive tilts z toward +x).
Quat PitchQuat(double pitch) { return Quat(std::cos(0.5 * pitch), 0.0, std::sin(0.5 * pitch), 0.0); }

// What a motion asks for at one frame, relative to the pelvis heading frame
// (the root at the origin with its yaw removed).
struct FrameDesign {
  std::array<Vec3, 2> anchor;         // ankle anchor targets (m)
  std::array<double, 2> foot_yaw{};   // foot yaw relative to the pelvis heading (rad)
  double pitch = 0.0;                 // pelvis forward tilt (rad)
  int stance = kLeft;                 // foot pinned to the floor this frame
  std::vector<double> upper;          // offsets from the init pose, non-leg joints
};

// A robot prepared for procedural motion: joint indices found by name, soft
// limits, the standing reference and scratch MuJoCo data.
class Rig {
 public:
  struct Leg {
    int hip_pitch = -1, hip_roll = -1, hip_yaw = -1, knee = -1, ankle_pitch = -1, ankle_roll = -1;
    int ankle_body = -1;  // body of the ankle pitch joint: its origin is the IK anchor
    int foot_body = -1;
    std::vector<int> foot_geoms;
    Vec3 anchor0;                  // anchor at the init pose, root at the origin
    Vec3 hip0;                     // hip-pitch joint centre at the init pose
    double ankle_pitch_offset = 0; // init ankle angles minus the level-sole solution
    double ankle_roll_offset = 0;
  };
  struct Arm {
    int shoulder_pitch = -1, shoulder_roll = -1, elbow = -1;
    int hand_body = -1;
    double elbow_flex_sign = -1.0;  // direction that brings the hand forward
    double elbow_straight = 0.0;    // elbow angle of the longest reach
  };

  explicit Rig(const RobotModel& robot);
  ~Rig() { mj_deleteData(d_); }
  Rig(const Rig&) = delete;
  Rig& operator=(const Rig&) = delete;

  const RobotModel& robot() const { return robot_; }
  int nj() const { return robot_.num_joints(); }
  const Leg& leg(int side) const { return leg_[side]; }
  const Arm& arm(int side) const { return arm_[side]; }
  int waist_yaw() const { return waist_yaw_; }
  int waist_pitch() const { return waist_pitch_; }
  const std::vector<double>& init() const { return robot_.init_pos(); }
  double ClampJoint(int j, double v) const { return Clamp(v, lo_[j], hi_[j]); }
  bool AtLimit(int j, double v) const { return v <= lo_[j] + 1e-9 || v >= hi_[j] - 1e-9; }
  // Hip-to-ankle length at the init pose and the longest length the gait uses.
  double leg_length() const { return leg_length_; }
  double reach_length() const { return reach_length_; }
  bool is_leg_joint(int j) const { return is_leg_[j] != 0; }

  // Solves the legs of `q` for the design's anchors and foot yaws with the
  // pelvis tilted by design.pitch, then levels the soles. Returns the largest
  // anchor error (m). Leaves d() at the final pose. Warm-starts from q and
  // from the previous call's hip-yaw correction (ResetWarmStart clears it).
  double SolveLegs(const FrameDesign& design, std::vector<double>* q);

  void ResetWarmStart() { yaw_bias_ = {0.0, 0.0}; }

  // Forward kinematics with the root at the origin, tilted by `pitch`.
  void Forward(double pitch, const std::vector<double>& q, bool with_com);

  // Lowest point of the foot collision geoms in the current d() (m).
  double LowestFootPoint() const;
  // Same, of one foot.
  double LowestPointOf(int side) const;
  // Horizontal position and yaw of a foot body in the current d().
  Eigen::Vector2d FootXy(int side) const {
    const double* x = d_->xpos + 3 * leg_[side].foot_body;
    return {x[0], x[1]};
  }
  double FootYaw(int side) const {
    const double* r = d_->xmat + 9 * leg_[side].foot_body;
    return std::atan2(r[3], r[0]);
  }

 private:
  int Find(const std::string& side, const std::string& part, bool required) const;
  void LevelAnkles(double pitch, std::vector<double>* q);

  const RobotModel& robot_;
  const mjModel* m_;
  mjData* d_;
  std::array<Leg, 2> leg_;
  std::array<Arm, 2> arm_;
  int waist_yaw_ = -1, waist_pitch_ = -1;
  std::vector<double> lo_, hi_;
  std::vector<char> is_leg_;
  double leg_length_ = 0.0, reach_length_ = 0.0;
  std::vector<double> jac_;
  std::array<double, 2> yaw_bias_{};
};

int Rig::Find(const std::string& side, const std::string& part, bool required) const {
  const auto& names = robot_.joint_names();
  for (size_t j = 0; j < names.size(); ++j) {
    if ((side.empty() || Has(names[j], side)) && Has(names[j], part)) return static_cast<int>(j);
  }
  if (required) {
    ThrowError("robot '{}' ({}): no joint whose name contains '{}' and '{}' (procedural motion needs it)",
               robot_.name(), robot_.spec_path(), side, part);
  }
  return -1;
}

Rig::Rig(const RobotModel& robot) : robot_(robot), m_(robot.model()), d_(mj_makeData(robot.model())) {
  const int n = nj();
  lo_.resize(n);
  hi_.resize(n);
  is_leg_.assign(n, 0);
  for (int j = 0; j < n; ++j) {
    const double lo = robot.joint_lower()[j], hi = robot.joint_upper()[j];
    lo_[j] = lo + kSoftMargin * (hi - lo);
    hi_[j] = hi - kSoftMargin * (hi - lo);
  }
  jac_.assign(3 * m_->nv, 0.0);
  const char* sides[2] = {"left", "right"};
  for (int s = 0; s < 2; ++s) {
    Leg& leg = leg_[s];
    leg.hip_pitch = Find(sides[s], "hip_pitch", true);
    leg.hip_roll = Find(sides[s], "hip_roll", true);
    leg.hip_yaw = Find(sides[s], "hip_yaw", true);
    leg.knee = Find(sides[s], "knee", true);
    leg.ankle_pitch = Find(sides[s], "ankle_pitch", true);
    leg.ankle_roll = Find(sides[s], "ankle_roll", true);
    for (int j : {leg.hip_pitch, leg.hip_roll, leg.hip_yaw, leg.knee, leg.ankle_pitch, leg.ankle_roll}) is_leg_[j] = 1;
    const int ap = robot.joint_ids()[leg.ankle_pitch], ar = robot.joint_ids()[leg.ankle_roll];
    leg.ankle_body = m_->jnt_bodyid[ap];
    leg.foot_body = robot.foot_body_ids()[s];
    // The level-sole solve assumes R_foot = R_pitch_frame * Ry(a) * Rx(b):
    // pitch about y, then roll about x on the foot body, both at the origin.
    const double* ax_p = m_->jnt_axis + 3 * ap;
    const double* ax_r = m_->jnt_axis + 3 * ar;
    const double* quat_r = m_->body_quat + 4 * m_->jnt_bodyid[ar];
    const bool layout_ok = m_->jnt_bodyid[ar] == leg.foot_body && m_->body_parentid[leg.foot_body] == leg.ankle_body &&
                           std::abs(ax_p[1] - 1.0) < 1e-6 && std::abs(ax_r[0] - 1.0) < 1e-6 &&
                           std::abs(quat_r[0] - 1.0) < 1e-6 && mju_norm3(m_->jnt_pos + 3 * ap) < 1e-9;
    if (!layout_ok) {
      ThrowError("robot '{}' ({}): {} ankle: expected an ankle-pitch (y axis) joint whose child foot body '{}' "
                 "carries the ankle-roll (x axis) joint with no rotation offset",
                 robot.name(), robot.spec_path(), sides[s], mj_id2name(m_, mjOBJ_BODY, leg.foot_body));
    }
    for (int g = 0; g < m_->ngeom; ++g) {
      if (m_->geom_bodyid[g] != leg.foot_body) continue;
      if (m_->geom_contype[g] == 0 && m_->geom_conaffinity[g] == 0) continue;
      leg.foot_geoms.push_back(g);
    }
    if (leg.foot_geoms.empty()) {
      ThrowError("robot '{}' ({}): foot body '{}' has no collision geoms", robot.name(), robot.spec_path(),
                 mj_id2name(m_, mjOBJ_BODY, leg.foot_body));
    }
    Arm& arm = arm_[s];
    arm.shoulder_pitch = Find(sides[s], "shoulder_pitch", true);
    arm.shoulder_roll = Find(sides[s], "shoulder_roll", true);
    arm.elbow = Find(sides[s], "elbow_pitch", false);
    if (arm.elbow < 0) arm.elbow = Find(sides[s], "elbow", true);
    for (size_t k = 0; k < robot.keypoint_names().size(); ++k) {
      const std::string& name = robot.keypoint_names()[k];
      if (Has(name, sides[s]) && Has(name, "hand")) arm.hand_body = robot.keypoint_body_ids()[k];
    }
    if (arm.hand_body < 0) arm.hand_body = m_->jnt_bodyid[robot.joint_ids()[arm.elbow]];
  }
  waist_yaw_ = Find("", "waist_yaw", false);
  waist_pitch_ = Find("", "waist_pitch", false);

  // Standing reference at the init pose.
  std::vector<double> q = init();
  for (int s = 0; s < 2; ++s) {
    q[leg_[s].ankle_pitch] = 0.0;
    q[leg_[s].ankle_roll] = 0.0;
  }
  Forward(0.0, q, false);
  for (int s = 0; s < 2; ++s) {
    const double* r = d_->xmat + 9 * leg_[s].foot_body;
    leg_[s].ankle_pitch_offset = init()[leg_[s].ankle_pitch] - std::atan2(r[6], r[8]);
    leg_[s].ankle_roll_offset = init()[leg_[s].ankle_roll] - std::atan2(-r[7], std::hypot(r[6], r[8]));
  }
  q = init();
  Forward(0.0, q, false);
  auto hip_to_ankle = [&]() {
    return (Vec3From(d_->xpos + 3 * leg_[kLeft].ankle_body) - Vec3From(d_->xanchor + 3 * robot.joint_ids()[leg_[kLeft].hip_pitch]))
        .norm();
  };
  for (int s = 0; s < 2; ++s) {
    leg_[s].anchor0 = Vec3From(d_->xpos + 3 * leg_[s].ankle_body);
    leg_[s].hip0 = Vec3From(d_->xanchor + 3 * robot.joint_ids()[leg_[s].hip_pitch]);
  }
  leg_length_ = hip_to_ankle();
  // Knee flexion is positive on both robots: the extended end is the lower limit.
  std::vector<double> q_ext = init();
  q_ext[leg_[kLeft].knee] = lo_[leg_[kLeft].knee] + 0.05;
  Forward(0.0, q_ext, false);
  const double extended = std::max(hip_to_ankle(), leg_length_);
  reach_length_ = leg_length_ + 0.7 * (extended - leg_length_);

  // Arms: the elbow direction that brings the hand forward, and the angle of
  // the straightest arm (largest shoulder-hand distance).
  for (int s = 0; s < 2; ++s) {
    Arm& arm = arm_[s];
    const int sp_body = m_->jnt_bodyid[robot.joint_ids()[arm.shoulder_pitch]];
    auto hand = [&](double elbow) {
      std::vector<double> qa = init();
      qa[arm.elbow] = elbow;
      Forward(0.0, qa, false);
      return Vec3From(d_->xpos + 3 * arm.hand_body);
    };
    const double e0 = init()[arm.elbow];
    arm.elbow_flex_sign = hand(e0 - 0.1).x() > hand(e0 + 0.1).x() ? -1.0 : 1.0;
    double best = -1.0;
    for (double e = lo_[arm.elbow]; e <= hi_[arm.elbow]; e += 0.01) {
      const Vec3 h = hand(e);
      const double dist = (h - Vec3From(d_->xpos + 3 * sp_body)).norm();
      if (dist > best) {
        best = dist;
        arm.elbow_straight = e;
      }
    }
  }
  Forward(0.0, init(), false);
}

void Rig::Forward(double pitch, const std::vector<double>& q, bool with_com) {
  const double origin[3] = {0.0, 0.0, 0.0};
  double quat[4];
  QuatToWxyz(PitchQuat(pitch), quat);
  WriteRobotQpos(robot_, origin, quat, q.data(), d_);
  mj_kinematics(m_, d_);
  if (with_com) mj_comPos(m_, d_);
}

// Level soles: with ankle angles (a, b) = 0 the foot frame is R_p; the sole is
// level when R_p Ry(a) Rx(b) = Rz(psi), i.e. Ry(a) Rx(b) Rz(-psi) = R_p^T, whose
// YXZ Euler angles are a = atan2(R_p[2][0], R_p[2][2]), b = asin(-R_p[2][1]).
// The init pose's small tilt is kept as an offset.
void Rig::LevelAnkles(double pitch, std::vector<double>* q) {
  for (int s = 0; s < 2; ++s) {
    (*q)[leg_[s].ankle_pitch] = 0.0;
    (*q)[leg_[s].ankle_roll] = 0.0;
  }
  Forward(pitch, *q, false);
  for (int s = 0; s < 2; ++s) {
    const double* r = d_->xmat + 9 * leg_[s].foot_body;
    const double a = std::atan2(r[6], r[8]);
    const double b = std::atan2(-r[7], std::hypot(r[6], r[8]));
    (*q)[leg_[s].ankle_pitch] = ClampJoint(leg_[s].ankle_pitch, a + leg_[s].ankle_pitch_offset);
    (*q)[leg_[s].ankle_roll] = ClampJoint(leg_[s].ankle_roll, b + leg_[s].ankle_roll_offset);
  }
}

double Rig::SolveLegs(const FrameDesign& design, std::vector<double>* q) {
  constexpr int kYawRounds = 8, kIkIterations = 30;
  constexpr double kTolerance = 1e-6, kDamping = 1e-4, kMaxStep = 0.2;
  // Hip yaw command = foot yaw + a correction (hip yaw axes tilt with the hip
  // pitch and roll on some robots), warm-started from the previous solve.
  std::array<double, 2> yaw_cmd = {design.foot_yaw[0] + yaw_bias_[0], design.foot_yaw[1] + yaw_bias_[1]};
  std::array<double, 2> prev_cmd{}, prev_actual{};
  double worst = 0.0;
  for (int round = 0; round < kYawRounds; ++round) {
    for (int s = 0; s < 2; ++s) {
      const int j = leg_[s].hip_yaw;
      (*q)[j] = ClampJoint(j, init()[j] + yaw_cmd[s]);
    }
    // Damped least squares on (hip pitch, hip roll, knee) per leg:
    // dq = J^T (J J^T + lambda I)^-1 e, e = anchor* - anchor.
    for (int it = 0; it < kIkIterations; ++it) {
      Forward(design.pitch, *q, true);
      worst = 0.0;
      for (int s = 0; s < 2; ++s) {
        const Leg& leg = leg_[s];
        const Vec3 e = design.anchor[s] - Vec3From(d_->xpos + 3 * leg.ankle_body);
        worst = std::max(worst, e.norm());
        if (e.norm() < kTolerance) continue;
        mj_jacBody(m_, d_, jac_.data(), nullptr, leg.ankle_body);
        const int joints[3] = {leg.hip_pitch, leg.hip_roll, leg.knee};
        Mat3 jac;
        for (int c = 0; c < 3; ++c) {
          const int dof = robot_.joint_dof_adr()[joints[c]];
          for (int r = 0; r < 3; ++r) jac(r, c) = jac_[r * m_->nv + dof];
        }
        const Mat3 jjt = jac * jac.transpose() + kDamping * Mat3::Identity();
        Vec3 dq = jac.transpose() * jjt.ldlt().solve(e);
        if (dq.norm() > kMaxStep) dq *= kMaxStep / dq.norm();
        for (int c = 0; c < 3; ++c) (*q)[joints[c]] = ClampJoint(joints[c], (*q)[joints[c]] + dq[c]);
      }
      if (worst < kTolerance) break;
    }
    LevelAnkles(design.pitch, q);
    Forward(design.pitch, *q, false);
    // Secant update of the hip-yaw command per leg (the foot turns by a
    // posture-dependent fraction of the hip yaw).
    double yaw_error = 0.0;
    for (int s = 0; s < 2; ++s) {
      const double actual = FootYaw(s);
      const double err = WrapAngle(design.foot_yaw[s] - actual);
      double slope = 1.0;
      if (round > 0 && std::abs(yaw_cmd[s] - prev_cmd[s]) > 1e-9) {
        slope = Clamp(WrapAngle(actual - prev_actual[s]) / (yaw_cmd[s] - prev_cmd[s]), 0.3, 2.0);
      }
      prev_cmd[s] = yaw_cmd[s];
      prev_actual[s] = actual;
      yaw_cmd[s] += err / slope;
      yaw_error = std::max(yaw_error, std::abs(err));
    }
    if (yaw_error < 1e-5) break;
  }
  for (int s = 0; s < 2; ++s) yaw_bias_[s] = yaw_cmd[s] - design.foot_yaw[s];
  worst = 0.0;
  for (int s = 0; s < 2; ++s) {
    worst = std::max(worst, (design.anchor[s] - Vec3From(d_->xpos + 3 * leg_[s].ankle_body)).norm());
  }
  return worst;
}

double Rig::LowestPointOf(int side) const {
  double lowest = 1e9;
  for (int g : leg_[side].foot_geoms) {
    lowest = std::min(lowest, GeomLowestPoint(m_, g, d_->geom_xpos + 3 * g, d_->geom_xmat + 9 * g).z());
  }
  return lowest;
}

double Rig::LowestFootPoint() const { return std::min(LowestPointOf(kLeft), LowestPointOf(kRight)); }

// Builds the clip: solves each frame's design, pins the stance foot, puts the
// lowest foot point on the floor, then completes the kinematics.
Clip Synthesize(Rig& rig, const std::string& name, double duration_s,
                const std::function<void(double, FrameDesign*)>& design_at) {
  const RobotModel& robot = rig.robot();
  const int nj = rig.nj();
  Clip clip;
  clip.name = name;
  clip.fps = kFps;
  clip.joint_names = robot.joint_names();
  clip.body_names = robot.keypoint_names();
  clip.Allocate(std::max(2, static_cast<int>(std::lround(duration_s * kFps)) + 1));

  std::vector<double> q = rig.init();
  FrameDesign design;
  design.upper.assign(nj, 0.0);
  // World pose of both feet (xy, yaw) after the previous frame.
  std::array<Eigen::Vector2d, 2> foot_xy;
  std::array<double, 2> foot_yaw{};
  for (int f = 0; f < clip.num_frames; ++f) {
    const double t = f / kFps;
    std::fill(design.upper.begin(), design.upper.end(), 0.0);
    design_at(t, &design);
    for (int j = 0; j < nj; ++j) {
      if (!rig.is_leg_joint(j)) q[j] = rig.ClampJoint(j, rig.init()[j] + design.upper[j]);
    }
    rig.SolveLegs(design, &q);
    // Root-frame foot poses from the final forward kinematics.
    std::array<Eigen::Vector2d, 2> local_xy = {rig.FootXy(kLeft), rig.FootXy(kRight)};
    std::array<double, 2> local_yaw = {rig.FootYaw(kLeft), rig.FootYaw(kRight)};
    const double root_z = -rig.LowestFootPoint();
    // Stance-foot pinning: root yaw psi = yaw_w - yaw_l, root xy = p_w - Rz(psi) p_l.
    double root_yaw = 0.0;
    Eigen::Vector2d root_xy(0.0, 0.0);
    if (f > 0) {
      const int s = design.stance;
      root_yaw = foot_yaw[s] - local_yaw[s];
      root_xy = foot_xy[s] - Rot2(root_yaw, local_xy[s]);
    }
    for (int s = 0; s < 2; ++s) {
      foot_xy[s] = root_xy + Rot2(root_yaw, local_xy[s]);
      foot_yaw[s] = root_yaw + local_yaw[s];
    }
    clip.root_pos[3 * f + 0] = root_xy.x();
    clip.root_pos[3 * f + 1] = root_xy.y();
    clip.root_pos[3 * f + 2] = root_z;
    QuatToWxyz((YawQuat(root_yaw) * PitchQuat(design.pitch)).normalized(), &clip.root_quat[4 * f]);
    std::copy(q.begin(), q.end(), clip.joint_pos.begin() + f * nj);
  }
  ComputeClipKinematics(robot, &clip);
  return clip;
}

// Envelope that ramps 0 -> 1 over `ramp` after t = 0 and 1 -> 0 before `end`.
double Envelope(double t, double ramp, double end) { return SmoothStep(t / ramp) * SmoothStep((end - t) / ramp); }

// ---------------------------------------------------------------------------
// Walking and turning.

class GaitPlan {
 public:
  GaitPlan(const Rig& rig, const ProceduralSpec& spec);
  // The design at clip time t: the gait runs between kRest holds of the
  // standing pose at both ends.
  void Design(double t, FrameDesign* design) const { DesignAt(t - kRest, design); }

 private:
  struct Step {
    double t_on, t_off;
    Eigen::Vector2d xy;  // world anchor position
    double yaw;
  };
  // The design at gait time t (0 = first step).
  void DesignAt(double t, FrameDesign* design) const;
  double Env(double t) const { return t <= 0.0 || t >= t_stop_ ? 0.0 : Envelope(t, ramp_, t_stop_); }
  // Pelvis ground pose on the design path (linear interpolation of the grid).
  void Pelvis(double t, Eigen::Vector2d* xy, double* yaw) const;
  void Foot(int side, double t, Eigen::Vector2d* xy, double* yaw, double* lift, bool* stance) const;
  // Gait phase in [0, 1): left stance covers [0, rho), right [1/2, 1/2 + rho).
  double Phase(double t) const { return t / period_ - std::floor(t / period_); }
  // Bob: z = -drop p(t), p = e (1 - (1 - c)^2), c = (1 + cos(4 pi s)) / 2 with
  // s the phase from the double-support centre (rho - 1/2) / 2: lowest (and
  // flat) around double support, highest in mid single support. The envelope
  // lags half a cycle at the end so the last steps still reach.
  double BobProfile(double t) const {
    const double s = Phase(t) - 0.5 * (kStanceFraction - 0.5);
    const double c = 0.5 * (1.0 + std::cos(4.0 * kPi * s));
    return std::max(Env(t), Env(t - 0.5 * period_)) * (1.0 - (1.0 - c) * (1.0 - c));
  }

  const Rig& rig_;
  double duration_ = 0.0, period_ = 1.0, ramp_ = 0.5, t_stop_ = 0.0;
  Eigen::Vector2d v_body_{0.0, 0.0};
  double turn_rate_ = 0.0, lift_ = 0.05, drop_ = 0.0, sway_ = 0.0, lean_ = 0.0, width_extra_ = 0.0;
  double arm_gain_ = 0.0;
  double grid_t0_ = 0.0, grid_dt_ = 0.002;
  std::vector<Eigen::Vector2d> grid_xy_;
  std::vector<double> grid_yaw_;
  std::array<std::vector<Step>, 2> steps_;
};

GaitPlan::GaitPlan(const Rig& rig, const ProceduralSpec& spec)
    : rig_(rig), duration_(spec.duration_s - 2.0 * kRest) {
  const double leg = rig.leg_length();
  const double speed = spec.speed_mps;
  v_body_ = Eigen::Vector2d(speed * std::cos(spec.direction_rad), speed * std::sin(spec.direction_rad));
  turn_rate_ = spec.turn_rate_rps;
  // Cadence: steps/s = (1.6 + 1.1 |v|) sqrt(0.6 m / leg) (Froude-like scaling);
  // cycle = 2 steps. Short enough that a stance rotates the foot <= 0.3 rad.
  const double steps_per_s = (1.6 + 1.1 * std::abs(speed)) * std::sqrt(0.6 / leg);
  period_ = 2.0 / steps_per_s;
  if (std::abs(turn_rate_) > 1e-9) period_ = std::min(period_, 2.0 * 0.3 / (kStanceFraction * std::abs(turn_rate_)));
  // Ramp in and out over 0.6 s; stop moving one cycle before the end so the
  // last steps bring the feet together.
  ramp_ = 0.6;
  double settle = period_;
  if (duration_ < 2.0 * ramp_ + settle + 0.5) {
    const double scale = duration_ / (2.0 * ramp_ + settle + 0.5);
    ramp_ *= scale;
    settle *= scale;
  }
  t_stop_ = duration_ - settle;
  const double stance_s = kStanceFraction * period_;
  lift_ = (0.04 + 0.04 * std::min(1.0, std::abs(speed))) * leg / 0.6;
  sway_ = 0.02 * leg / 0.6;
  lean_ = 0.06 * v_body_.x();
  // Outward foot offset so sidesteps and turns never cross the feet.
  width_extra_ = 0.5 * std::abs(v_body_.y()) * stance_s + 0.03 * std::min(1.0, std::abs(turn_rate_));
  arm_gain_ = 1.2 * 0.6 / leg;

  // Pelvis path: psi' = e(t) omega, p' = e(t) Rz(psi) v_body (midpoint rule).
  grid_t0_ = -2.0 * period_;
  const int n = static_cast<int>(std::ceil((duration_ + 4.0 * period_) / grid_dt_)) + 1;
  grid_xy_.assign(n, Eigen::Vector2d::Zero());
  grid_yaw_.assign(n, 0.0);
  for (int i = 1; i < n; ++i) {
    const double tm = grid_t0_ + (i - 0.5) * grid_dt_;
    const double e = Env(tm);
    const double yaw_mid = grid_yaw_[i - 1] + 0.5 * grid_dt_ * e * turn_rate_;
    grid_yaw_[i] = grid_yaw_[i - 1] + grid_dt_ * e * turn_rate_;
    grid_xy_[i] = grid_xy_[i - 1] + grid_dt_ * e * Rot2(yaw_mid, v_body_);
  }

  // Footsteps: left stance starts at k T, right at (k + 1/2) T; each foot is
  // placed under its hip (plus the outward offset) at mid-stance. Stances
  // already begun at t = 0 keep the standing placement.
  for (int s = 0; s < 2; ++s) {
    const double phase = s == kLeft ? 0.0 : 0.5;
    const Eigen::Vector2d nominal(rig.leg(s).anchor0.x(), rig.leg(s).anchor0.y());
    const double outward = s == kLeft ? 1.0 : -1.0;
    for (int k = -2;; ++k) {
      Step step;
      step.t_on = (k + phase) * period_;
      step.t_off = step.t_on + stance_s;
      const double t_place = step.t_on <= 0.0 ? 0.0 : step.t_on + 0.5 * stance_s;
      Eigen::Vector2d p;
      double yaw;
      Pelvis(t_place, &p, &yaw);
      step.xy = p + Rot2(yaw, nominal + Eigen::Vector2d(0.0, outward * width_extra_ * Env(t_place)));
      step.yaw = yaw;
      steps_[s].push_back(step);
      if (step.t_on > duration_ + period_) break;
    }
  }

  // Bob depth: the pelvis lowers in double support far enough that every
  // foot within 1 cm of the floor lies within reach_length of its hip (a
  // higher swing foot that cannot reach just passes a little higher). With
  // the bob off, a target at horizontal distance r and depth h below the hip
  // needs the pelvis lower by h - sqrt(L_reach^2 - r^2); the bob profile
  // p(t) scales the depth, so drop = max_t need(t) / p(t).
  drop_ = 0.0;
  double needed = 0.0;
  FrameDesign probe;
  probe.upper.assign(rig.nj(), 0.0);
  const double reach = rig.reach_length();
  for (double t = 0.0; t <= duration_; t += 0.01) {
    DesignAt(t, &probe);
    const double profile = std::max(BobProfile(t), 0.3);
    for (int s = 0; s < 2; ++s) {
      Eigen::Vector2d xy;
      double foot_yaw, lift;
      bool stance;
      Foot(s, t, &xy, &foot_yaw, &lift, &stance);
      if (lift > 0.01) continue;
      const Vec3 hip = PitchQuat(probe.pitch) * rig.leg(s).hip0;
      const Vec3 rel = probe.anchor[s] - hip;
      const double r2 = rel.x() * rel.x() + rel.y() * rel.y();
      const double need = -rel.z() - std::sqrt(std::max(reach * reach - r2, 0.25 * leg * leg));
      needed = std::max(needed, need / profile);
    }
  }
  drop_ = std::max(0.008 * leg / 0.6 * std::min(1.0, std::abs(speed) / 0.5), needed);
}

void GaitPlan::Pelvis(double t, Eigen::Vector2d* xy, double* yaw) const {
  const double u = (t - grid_t0_) / grid_dt_;
  const int n = static_cast<int>(grid_yaw_.size());
  const int i = std::clamp(static_cast<int>(std::floor(u)), 0, n - 2);
  const double a = Clamp(u - i, 0.0, 1.0);
  *xy = (1.0 - a) * grid_xy_[i] + a * grid_xy_[i + 1];
  *yaw = (1.0 - a) * grid_yaw_[i] + a * grid_yaw_[i + 1];
}

void GaitPlan::Foot(int side, double t, Eigen::Vector2d* xy, double* yaw, double* lift, bool* stance) const {
  const auto& steps = steps_[side];
  for (size_t k = 0; k + 1 < steps.size(); ++k) {
    const Step& a = steps[k];
    const Step& b = steps[k + 1];
    if (t < a.t_on) continue;
    if (t < a.t_off) {
      *xy = a.xy;
      *yaw = a.yaw;
      *lift = 0.0;
      *stance = true;
      return;
    }
    if (t < b.t_on) {
      // Swing: lift first, then a minimum-jerk move from a to b over the
      // middle 80%, lift proportional to the step.
      const double x = (t - a.t_off) / (b.t_on - a.t_off);
      const double m = MinJerk((x - 0.1) / 0.8);
      *xy = a.xy + m * (b.xy - a.xy);
      *yaw = a.yaw + m * WrapAngle(b.yaw - a.yaw);
      const double size = std::max({Env(a.t_off), Env(b.t_on), (b.xy - a.xy).norm() / 0.05,
                                    std::abs(WrapAngle(b.yaw - a.yaw)) / 0.15});
      *lift = lift_ * std::min(1.0, size) * LiftProfile(x);
      *stance = false;
      return;
    }
  }
  *xy = steps.back().xy;
  *yaw = steps.back().yaw;
  *lift = 0.0;
  *stance = true;
}

void GaitPlan::DesignAt(double t, FrameDesign* design) const {
  Eigen::Vector2d p;
  double yaw;
  Pelvis(t, &p, &yaw);
  const double e = Env(t);
  // Double support is centred at phase (rho - 1/2) / 2 and that + 1/2.
  const double s = Phase(t) - 0.5 * (kStanceFraction - 0.5);
  const double height = -drop_ * BobProfile(t);
  // Sway: y = sway e sin(2 pi s), over the stance foot in single support.
  const double sway = sway_ * e * std::sin(2.0 * kPi * s);
  design->pitch = lean_ * e;
  std::array<bool, 2> in_stance{};
  for (int side = 0; side < 2; ++side) {
    Eigen::Vector2d xy;
    double foot_yaw, lift;
    bool stance;
    Foot(side, t, &xy, &foot_yaw, &lift, &stance);
    in_stance[side] = stance;
    const Eigen::Vector2d rel = Rot2(-yaw, xy - p) - Eigen::Vector2d(0.0, sway);
    const Vec3& a0 = rig_.leg(side).anchor0;
    design->anchor[side] = Vec3(rel.x(), rel.y(), a0.z() + lift - height);
    design->foot_yaw[side] = WrapAngle(foot_yaw - yaw);
    // Arms swing against the same-side leg: pitch offset = k (x_foot - x_nominal).
    design->upper[rig_.arm(side).shoulder_pitch] = arm_gain_ * (rel.x() - a0.x());
    design->upper[rig_.arm(side).elbow] = rig_.arm(side).elbow_flex_sign * 0.15 * e;
  }
  // Keep the pinned foot while it stands; otherwise the one that stands.
  if (!in_stance[design->stance]) design->stance = in_stance[kLeft] ? kLeft : kRight;
}

// ---------------------------------------------------------------------------
// Motions in place (both feet planted).

// Feet at their standing anchors shifted forward by `forward` and up by
// `-height` relative to the pelvis.
void PlantedFeet(const Rig& rig, double height, double forward, FrameDesign* design) {
  for (int s = 0; s < 2; ++s) {
    const Vec3& a0 = rig.leg(s).anchor0;
    design->anchor[s] = Vec3(a0.x() + forward, a0.y(), a0.z() - height);
    design->foot_yaw[s] = 0.0;
  }
  design->stance = kLeft;
}

// Squat posture at depth `depth` (m) scaled by s in [0, 1]: the pelvis lowers,
// moves back over the heels and tilts forward.
void SquatPose(const Rig& rig, double depth, double s, FrameDesign* design) {
  PlantedFeet(rig, -depth * s, 0.3 * depth * s, design);
  design->pitch = 0.5 * depth / rig.leg_length() * s;
}

// Deepest squat (m) whose IK lands within 1 mm with level soles, at most
// 38% of the leg length.
double MaxSquatDepth(Rig& rig) {
  double ok = 0.0, bad = 0.38 * rig.leg_length();
  FrameDesign design;
  design.upper.assign(rig.nj(), 0.0);
  for (int i = 0; i < 14; ++i) {
    const double depth = 0.5 * (ok + bad);
    SquatPose(rig, depth, 1.0, &design);
    std::vector<double> q = rig.init();
    bool good = true;
    // Approach in a few stages, as a clip would.
    for (double s : {0.25, 0.5, 0.75, 1.0}) {
      SquatPose(rig, depth, s, &design);
      good = rig.SolveLegs(design, &q) < 1e-3;
    }
    // Level soles: no ankle joint at its soft limit.
    for (int side = 0; side < 2 && good; ++side) {
      for (int j : {rig.leg(side).ankle_pitch, rig.leg(side).ankle_roll}) good = good && !rig.AtLimit(j, q[j]);
    }
    (good ? ok : bad) = depth;
  }
  rig.ResetWarmStart();
  return ok;
}

void ValidateSpec(const ProceduralSpec& spec) {
  auto fail = [&](const char* field, double value, const char* expected) {
    ThrowError("procedural spec '{}': field {}: {} (expected {})", spec.name, field, value, expected);
  };
  if (!(spec.duration_s >= 1.0 && spec.duration_s <= 600.0)) fail("duration_s", spec.duration_s, "1..600 s");
  if (!(std::abs(spec.speed_mps) <= 1.5)) fail("speed_mps", spec.speed_mps, "|v| <= 1.5 m/s");
  if (!std::isfinite(spec.direction_rad)) fail("direction_rad", spec.direction_rad, "a finite angle");
  if (!(std::abs(spec.speed_mps * std::sin(spec.direction_rad)) <= 0.5)) {
    fail("speed_mps", spec.speed_mps, "a sideways component |v sin(direction)| <= 0.5 m/s");
  }
  if (!(std::abs(spec.turn_rate_rps) <= 1.5)) fail("turn_rate_rps", spec.turn_rate_rps, "|rate| <= 1.5 rad/s");
  if (!(spec.amplitude >= 0.0 && spec.amplitude <= 1.0)) fail("amplitude", spec.amplitude, "0..1");
  if (!(spec.period_s >= 0.5 && spec.period_s <= 60.0)) fail("period_s", spec.period_s, "0.5..60 s");
}

// Cyclic motions run whole cycles between 0.5 s rests at both ends: the
// period shrinks so a whole number of cycles fits.
double FitPeriod(double duration, double period) {
  const double usable = std::max(duration - 1.0, 0.5);
  return usable / std::max(1.0, std::floor(usable / period));
}

// Time into the cycles (clamped to the active span).
double CycleTime(double t, double duration) { return Clamp(t - 0.5, 0.0, std::max(duration - 1.0, 0.5)); }

}  // namespace

Clip GenerateMotion(const RobotModel& robot, const ProceduralSpec& spec) {
  ValidateSpec(spec);
  Rig rig(robot);
  const std::string name = spec.name.empty() ? "procedural" : spec.name;
  const double dur = spec.duration_s, amp = spec.amplitude;
  const Rig::Arm& la = rig.arm(kLeft);
  const Rig::Arm& ra = rig.arm(kRight);
  switch (spec.kind) {
    case MotionKind::kWalk:
    case MotionKind::kTurn: {
      // kTurn is a stepping turn; speed_mps adds travel (0 = in place).
      const GaitPlan plan(rig, spec);
      return Synthesize(rig, name, dur, [&](double t, FrameDesign* d) { plan.Design(t, d); });
    }
    case MotionKind::kSquat: {
      const double depth = amp * MaxSquatDepth(rig);
      const double period = FitPeriod(dur, spec.period_s);
      return Synthesize(rig, name, dur, [&](double t, FrameDesign* d) {
        const double tc = CycleTime(t, dur);
        const double s = std::pow(std::sin(kPi * tc / period), 2);  // depth fraction
        SquatPose(rig, depth, s, d);
        // Arms forward for balance.
        d->upper[la.shoulder_pitch] = d->upper[ra.shoulder_pitch] = -0.9 * s;
      });
    }
    case MotionKind::kLift: {
      const double depth = (0.4 + 0.6 * amp) * MaxSquatDepth(rig);
      const double period = FitPeriod(dur, spec.period_s);
      return Synthesize(rig, name, dur, [&](double t, FrameDesign* d) {
        const double tc = CycleTime(t, dur);
        const double s = std::pow(std::sin(kPi * tc / period), 2);
        // Arms lag the squat: they reach low at the bottom, then rise forward
        // and up while standing, then come down.
        const double phase = tc / period - std::floor(tc / period);
        const double arm = std::pow(std::sin(kPi * Clamp((phase - 0.15) / 0.85, 0.0, 1.0)), 2);
        SquatPose(rig, depth, s, d);
        for (const Rig::Arm* a : {&la, &ra}) {
          d->upper[a->shoulder_pitch] = -(0.6 + 0.8 * amp) * arm;
          d->upper[a->elbow] = a->elbow_flex_sign * 0.5 * amp * arm;
        }
        if (rig.waist_pitch() >= 0) d->upper[rig.waist_pitch()] = 0.25 * s;
      });
    }
    case MotionKind::kArmSwing: {
      const double period = spec.period_s;
      return Synthesize(rig, name, dur, [&](double t, FrameDesign* d) {
        const double e = Envelope(t - kRest, 0.5, dur - 2.0 * kRest);
        const double w = std::sin(2.0 * kPi * t / period);
        PlantedFeet(rig, 0.0, 0.0, d);
        d->upper[la.shoulder_pitch] = 0.8 * amp * e * w;
        d->upper[ra.shoulder_pitch] = -0.8 * amp * e * w;
        d->upper[la.elbow] = la.elbow_flex_sign * 0.3 * amp * e * (0.5 - 0.5 * w);
        d->upper[ra.elbow] = ra.elbow_flex_sign * 0.3 * amp * e * (0.5 + 0.5 * w);
        if (rig.waist_yaw() >= 0) d->upper[rig.waist_yaw()] = -0.2 * amp * e * w;
      });
    }
    case MotionKind::kReach: {
      const double period = FitPeriod(dur, spec.period_s);
      return Synthesize(rig, name, dur, [&](double t, FrameDesign* d) {
        const double tc = CycleTime(t, dur);
        const double r = std::pow(std::sin(kPi * tc / period), 2);
        // Cycles alternate both arms, left, right.
        const int cycle = std::min(static_cast<int>(tc / period), 1000);
        const int mode = cycle % 3;
        PlantedFeet(rig, -0.02 * r, 0.0, d);
        for (int side = 0; side < 2; ++side) {
          if ((mode == 1 && side == kRight) || (mode == 2 && side == kLeft)) continue;
          const Rig::Arm& a = rig.arm(side);
          d->upper[a.shoulder_pitch] = -(0.8 + 0.9 * amp) * r;
          d->upper[a.elbow] = 0.85 * (a.elbow_straight - rig.init()[a.elbow]) * r;
        }
        if (rig.waist_pitch() >= 0) d->upper[rig.waist_pitch()] = 0.3 * amp * r;
        if (rig.waist_yaw() >= 0 && mode != 0) d->upper[rig.waist_yaw()] = (mode == 1 ? -0.2 : 0.2) * amp * r;
      });
    }
    case MotionKind::kStand: {
      const double period = spec.period_s;
      return Synthesize(rig, name, dur, [&](double t, FrameDesign* d) {
        const double e = Envelope(t - kRest, 0.5, dur - 2.0 * kRest);
        const double w = std::sin(2.0 * kPi * t / period);
        PlantedFeet(rig, -0.01 * amp * e * (0.5 - 0.5 * std::cos(2.0 * kPi * t / period)), 0.0, d);
        if (rig.waist_yaw() >= 0) d->upper[rig.waist_yaw()] = 0.08 * amp * e * w;
        d->upper[la.shoulder_pitch] = 0.08 * amp * e * w;
        d->upper[ra.shoulder_pitch] = -0.08 * amp * e * w;
      });
    }
  }
  ThrowError("procedural spec '{}': field kind: {} (unknown)", name, static_cast<int>(spec.kind));
}

std::vector<ProceduralSpec> ProceduralSpecs(int count, uint64_t seed, bool stratified) {
  if (count < 0) ThrowError("ProceduralSpecs: count: {} (expected >= 0)", count);
  // Variants and their shares of the set.
  enum Variant { kFwd, kBwd, kSide, kDiag, kWalkTurn, kTurnInPlace, kSquatV, kArms, kReachV, kLiftV, kStandV, kNum };
  constexpr std::array<double, kNum> kShare = {0.28, 0.10, 0.07, 0.07, 0.12, 0.10, 0.08, 0.05, 0.05, 0.05, 0.03};
  std::vector<ProceduralSpec> specs;
  specs.reserve(count);
  for (int i = 0; i < count; ++i) {
    Rng rng(seed, static_cast<uint64_t>(i));
    double u = rng.Uniform();
    int variant = 0;
    while (variant < kNum - 1 && u >= kShare[variant]) u -= kShare[variant++];
    if (stratified) variant = i % kNum;
    ProceduralSpec s;
    s.duration_s = rng.Uniform(4.0, 12.0);
    const double side = rng.Uniform() < 0.5 ? 1.0 : -1.0;
    std::string label;
    double value = 0.0;
    switch (variant) {
      case kFwd:
        s.kind = MotionKind::kWalk;
        s.speed_mps = value = rng.Uniform(0.2, 1.0);
        s.turn_rate_rps = 0.0;
        label = "walk_fwd";
        break;
      case kBwd:
        s.kind = MotionKind::kWalk;
        s.speed_mps = -rng.Uniform(0.2, 0.6);
        value = -s.speed_mps;
        s.turn_rate_rps = 0.0;
        label = "walk_bwd";
        break;
      case kSide:
        s.kind = MotionKind::kWalk;
        s.speed_mps = value = rng.Uniform(0.15, 0.35);
        s.direction_rad = side * 0.5 * kPi;
        s.turn_rate_rps = 0.0;
        label = side > 0 ? "walk_left" : "walk_right";
        break;
      case kDiag:
        s.kind = MotionKind::kWalk;
        s.direction_rad = side * rng.Uniform(0.3, 0.8);
        s.speed_mps = value = std::min(rng.Uniform(0.2, 0.7), 0.35 / std::sin(std::abs(s.direction_rad)));
        s.turn_rate_rps = 0.0;
        label = side > 0 ? "walk_diag_left" : "walk_diag_right";
        break;
      case kWalkTurn:
        s.kind = MotionKind::kWalk;
        s.speed_mps = value = rng.Uniform(0.2, 0.8);
        s.turn_rate_rps = side * rng.Uniform(0.2, 0.8);
        label = side > 0 ? "walk_turn_left" : "walk_turn_right";
        break;
      case kTurnInPlace:
        s.kind = MotionKind::kTurn;
        s.speed_mps = 0.0;
        s.turn_rate_rps = side * rng.Uniform(0.3, 1.0);
        value = std::abs(s.turn_rate_rps);
        label = side > 0 ? "turn_left" : "turn_right";
        break;
      case kSquatV:
        s.kind = MotionKind::kSquat;
        s.amplitude = value = rng.Uniform(0.3, 1.0);
        s.period_s = rng.Uniform(2.0, 4.0);
        label = "squat";
        break;
      case kArms:
        s.kind = MotionKind::kArmSwing;
        s.amplitude = value = rng.Uniform(0.3, 1.0);
        s.period_s = rng.Uniform(1.0, 2.5);
        label = "arm_swing";
        break;
      case kReachV:
        s.kind = MotionKind::kReach;
        s.amplitude = value = rng.Uniform(0.3, 1.0);
        s.period_s = rng.Uniform(2.0, 4.0);
        label = "reach";
        break;
      case kLiftV:
        s.kind = MotionKind::kLift;
        s.amplitude = value = rng.Uniform(0.3, 1.0);
        s.period_s = rng.Uniform(3.0, 5.0);
        label = "lift";
        break;
      default:
        s.kind = MotionKind::kStand;
        s.amplitude = value = rng.Uniform(0.2, 1.0);
        s.period_s = rng.Uniform(2.0, 4.0);
        label = "stand";
        break;
    }
    s.name = fmt::format("{}_{:.2f}_{:03d}", label, value, i);
    specs.push_back(s);
  }
  return specs;
}

std::vector<ProceduralSpec> SlowWalkSpecs(int count, uint64_t seed) {
  if (count < 0) ThrowError("SlowWalkSpecs: count: {} (expected >= 0)", count);
  std::vector<ProceduralSpec> specs;
  specs.reserve(count);
  for (int i = 0; i < count; ++i) {
    Rng rng(seed, static_cast<uint64_t>(i));
    ProceduralSpec s;
    s.kind = MotionKind::kWalk;
    s.speed_mps = rng.Uniform(0.2, 0.4);
    s.direction_rad = 0.0;
    s.turn_rate_rps = 0.0;
    s.duration_s = rng.Uniform(6.0, 12.0);
    s.name = fmt::format("walk_slow_{:.2f}_{:03d}", s.speed_mps, i);
    specs.push_back(s);
  }
  return specs;
}

std::vector<ProceduralSpec> SlowTurnSpecs(int count, uint64_t seed) {
  if (count < 0) ThrowError("SlowTurnSpecs: count: {} (expected >= 0)", count);
  std::vector<ProceduralSpec> specs;
  specs.reserve(count);
  for (int i = 0; i < count; ++i) {
    Rng rng(seed, static_cast<uint64_t>(i));
    ProceduralSpec s;
    s.kind = MotionKind::kTurn;
    s.speed_mps = rng.Uniform(0.15, 0.3);
    s.direction_rad = 0.0;
    // Left and right turns alternate.
    s.turn_rate_rps = (i % 2 == 0 ? 1.0 : -1.0) * rng.Uniform(0.15, 0.4);
    s.duration_s = rng.Uniform(6.0, 12.0);
    s.name = fmt::format("walk_turn_slow_{:.2f}_{:+.2f}_{:03d}", s.speed_mps, s.turn_rate_rps, i);
    specs.push_back(s);
  }
  return specs;
}

}  // namespace heft

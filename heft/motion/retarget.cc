// Retargeting: targets from the scaled source skeleton, per-frame damped
// least-squares IK on MuJoCo kinematics, then a per-frame ground shift and
// foot-contact labels. See retarget.h for the method.
#include "heft/motion/retarget.h"

#include "heft/robot/geometry.h"

#include <algorithm>
#include <filesystem>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include <Eigen/Cholesky>
#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/common/text_proto.h"
#include "heft/motion/clip_kinematics.h"
#include "heft/robot/robot_state.h"

namespace heft {
namespace {

// Weight of the root orientation error (per rad^2; positions are per m^2):
// 1 rad counts like 0.32 m.
constexpr double kRootOrientationWeight = 0.1;
// IK stops when the largest step component is below this (m or rad).
constexpr double kStepTolerance = 1e-5;
// The first frame starts from the init pose and gets more iterations.
constexpr int kFirstFrameIterationFactor = 5;
// Half window of the ground reference for contact labels (s).
constexpr double kGroundWindowS = 0.5;
// Pass 2, contact feet: weight (m^-2) of the held xy and of the lowest
// foot point on the floor, and of the flat-foot tilt (rad^-2).
constexpr double kFootLockWeight = 100.0;
constexpr double kFootGroundWeight = 100.0;
constexpr double kFootFlatWeight = 1.0;
// A contact segment is re-anchored when the foot wanders this far (m).
constexpr double kLockRadiusM = 0.05;
// Frames before and after a segment pulled toward its anchor.
constexpr int kLockBlendFrames = 2;
// Branch escape: when a pair is still this far from its target after the
// warm-started solve (m), the joints between the root and that body are
// reset to the init pose and solved again (kReseedIterationFactor x
// iterations); the lower-cost solution is kept.
constexpr double kReseedErrorM = 0.06;
constexpr int kReseedIterationFactor = 3;

using MatX = Eigen::MatrixXd;
using VecX = Eigen::VectorXd;
using JacMap = Eigen::Map<const Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>>;

// One resolved pair and how its target is built.
struct Pair {
  int source = -1;  // human joint
  int body = -1;    // robot body
  double weight = 1.0;
  Vec3 offset = Vec3::Zero();
  int side = -1;     // leg pair of foot 0/1, or -1
  bool root = false;  // the pair on the robot's root body
  // Chained pairs: target = target(anchor) + chain_scale * (p - p_anchor);
  // anchor -1 = the root target and the source root joint.
  int anchor = -1;
  double chain_scale = 1.0;
  int depth = 0;  // source depth, for evaluation order
};

std::string ConfigName(const config::RetargetConfig& c) {
  return fmt::format("retarget config '{}_to_{}'", c.source_skeleton().empty() ? "?" : c.source_skeleton(),
                     c.robot().empty() ? "?" : c.robot());
}

// Field-by-field checks shared by LoadRetargetConfig and Retarget.
void ValidateConfig(const config::RetargetConfig& c, const std::string& where) {
  if (c.pairs_size() == 0) ThrowError("{}: field pairs: empty (need at least one source/robot_body pair)", where);
  for (int i = 0; i < c.pairs_size(); ++i) {
    const auto& p = c.pairs(i);
    if (p.source().empty()) {
      ThrowError("{}: field pairs[{}].source: missing (pair with robot_body '{}')", where, i, p.robot_body());
    }
    if (p.robot_body().empty()) {
      ThrowError("{}: field pairs[{}].robot_body: missing (pair with source '{}')", where, i, p.source());
    }
    if (!(p.weight() >= 0) || !std::isfinite(p.weight())) {
      ThrowError("{}: field pairs[{}].weight: {} (expected a finite value >= 0)", where, i, p.weight());
    }
    if (p.offset_m_size() != 0 && p.offset_m_size() != 3) {
      ThrowError("{}: field pairs[{}].offset_m: {} values (expected 0 or 3)", where, i, p.offset_m_size());
    }
  }
  for (int i = 0; i < c.skeleton_joints_size(); ++i) {
    if (c.skeleton_joints(i).empty()) ThrowError("{}: field skeleton_joints[{}]: empty (a joint name)", where, i);
  }
  if (c.ik_iterations() < 1) ThrowError("{}: field ik_iterations: {} (expected >= 1)", where, c.ik_iterations());
  if (!(c.ik_damping() >= 0)) ThrowError("{}: field ik_damping: {} (expected >= 0)", where, c.ik_damping());
  if (!(c.posture_weight() >= 0)) {
    ThrowError("{}: field posture_weight: {} (expected >= 0)", where, c.posture_weight());
  }
  if (!(c.scale() >= 0)) ThrowError("{}: field scale: {} (expected > 0, or 0 for automatic)", where, c.scale());
  if (!(c.contact_height_m() > 0)) {
    ThrowError("{}: field contact_height_m: {} (expected > 0)", where, c.contact_height_m());
  }
  if (!(c.contact_speed_mps() > 0)) {
    ThrowError("{}: field contact_speed_mps: {} (expected > 0)", where, c.contact_speed_mps());
  }
}

// True if body `a` is `b` or one of its ancestors.
bool IsAncestorOrSelf(const mjModel* m, int a, int b) {
  while (b > 0) {
    if (a == b) return true;
    b = m->body_parentid[b];
  }
  return a == b;
}

int BodyDepth(const mjModel* m, int b) {
  int depth = 0;
  while (b > 0) {
    b = m->body_parentid[b];
    ++depth;
  }
  return depth;
}

// Collision geoms (contype or conaffinity set) on a body and its subtree.
std::vector<int> CollisionGeoms(const mjModel* m, int body) {
  std::vector<int> geoms;
  for (int g = 0; g < m->ngeom; ++g) {
    if (m->geom_contype[g] == 0 && m->geom_conaffinity[g] == 0) continue;
    if (IsAncestorOrSelf(m, body, m->geom_bodyid[g])) geoms.push_back(g);
  }
  return geoms;
}

// Lowest point of a set of geoms (after mj_kinematics).
Vec3 LowestPointOf(const mjModel* m, const mjData* d, const std::vector<int>& geoms) {
  Vec3 lowest(0, 0, std::numeric_limits<double>::infinity());
  for (int g : geoms) {
    const Vec3 p = GeomLowestPoint(m, g, d->geom_xpos + 3 * g, d->geom_xmat + 9 * g);
    if (p.z() < lowest.z()) lowest = p;
  }
  return lowest;
}

double LowestPoint(const mjModel* m, const mjData* d, const std::vector<int>& geoms) {
  return LowestPointOf(m, d, geoms).z();
}

// World rotation vector taking orientation `from` to `to`: Log(to from^-1).
Vec3 RotationError(const Quat& to, const Quat& from) {
  Quat dq = to * from.conjugate();
  if (dq.w() < 0) dq.coeffs() *= -1.0;
  const Vec3 v(dq.x(), dq.y(), dq.z());
  const double sin_half = v.norm();
  if (sin_half < 1e-12) return 2.0 * v;
  return v / sin_half * (2.0 * std::atan2(sin_half, dq.w()));
}

// A position target for a body origin with per-axis world weights (m^-2).
struct PositionTask {
  int body = -1;
  Vec3 target = Vec3::Zero();
  Vec3 weight = Vec3::Ones();
};

// An orientation target for a body (weight per rad^2). tilt_only: only the
// body's z axis is pulled to world z (roll and pitch; yaw stays free).
struct OrientationTask {
  int body = -1;
  Quat target = Quat::Identity();
  double weight = 1.0;
  bool tilt_only = false;
};

// Puts the lowest point of a body's collision geoms at height z (weight
// per m^2): the point is found again every iteration, so a tilted foot
// lands on its lowest edge.
struct GroundTask {
  int body = -1;
  const std::vector<int>* geoms = nullptr;
  double z = 0.0;
  double weight = 1.0;
};

// Per-frame damped least-squares IK over the whole qpos.
class KeypointIk {
 public:
  KeypointIk(const RobotModel& robot, const config::RetargetConfig& config)
      : robot_(robot), m_(robot.model()), config_(config), nv_(m_->nv), h_(nv_, nv_), h0_(nv_, nv_), g_(nv_),
        g0_(nv_), dq_(nv_), jac_(3 * nv_), llt_(nv_) {
    locked_.assign(nv_, 0);
    lock_value_.assign(nv_, 0.0);
  }

  // Moves d->qpos toward the tasks; returns the iterations used. Joints
  // stay inside their ranges.
  int Solve(mjData* d, const std::vector<PositionTask>& positions, const std::vector<OrientationTask>& rotations,
            const std::vector<GroundTask>& grounds, int max_iterations) {
    const int nj = robot_.num_joints();
    const auto& qadr = robot_.joint_qpos_adr();
    const auto& dadr = robot_.joint_dof_adr();
    const auto& lo = robot_.joint_lower();
    const auto& hi = robot_.joint_upper();
    int it = 0;
    for (; it < max_iterations; ++it) {
      mj_kinematics(m_, d);
      mj_comPos(m_, d);
      // Normal equations: H = sum J^T W J + w_p P + lambda I,
      // g = sum J^T W e + w_p P (q_init - q).
      h0_.setZero();
      g0_.setZero();
      for (const PositionTask& t : positions) {
        mj_jacBody(m_, d, jac_.data(), nullptr, t.body);
        const JacMap j(jac_.data(), 3, nv_);
        const Vec3 e = t.target - Vec3From(d->xpos + 3 * t.body);
        h0_.noalias() += j.transpose() * t.weight.asDiagonal() * j;
        g0_.noalias() += j.transpose() * t.weight.cwiseProduct(e);
      }
      for (const GroundTask& t : grounds) {
        // One row: d(z of the point)/dq = row 2 of the point Jacobian.
        const Vec3 point = LowestPointOf(m_, d, *t.geoms);
        mj_jac(m_, d, jac_.data(), nullptr, point.data(), t.body);
        const JacMap j(jac_.data(), 3, nv_);
        const auto jz = j.row(2);
        h0_.noalias() += t.weight * jz.transpose() * jz;
        g0_.noalias() += t.weight * (t.z - point.z()) * jz.transpose();
      }
      for (const OrientationTask& t : rotations) {
        mj_jacBody(m_, d, nullptr, jac_.data(), t.body);
        const JacMap j(jac_.data(), 3, nv_);
        if (t.tilt_only) {
          // e = angle * (z_b x z_w) / |z_b x z_w|; rows x, y of the world
          // angular Jacobian (rotations about world z do not tilt).
          const double* r = d->xmat + 9 * t.body;
          const Vec3 zb(r[2], r[5], r[8]);
          const Vec3 axis = zb.cross(Vec3::UnitZ());
          const double sin_a = axis.norm();
          const Vec3 e = sin_a < 1e-12 ? Vec3::Zero() : Vec3(axis / sin_a * std::atan2(sin_a, zb.z()));
          const auto jt = j.topRows<2>();
          h0_.noalias() += t.weight * jt.transpose() * jt;
          g0_.noalias() += t.weight * jt.transpose() * e.head<2>();
        } else {
          const Vec3 e = RotationError(t.target, QuatFromWxyz(d->xquat + 4 * t.body));
          h0_.noalias() += t.weight * j.transpose() * j;
          g0_.noalias() += t.weight * j.transpose() * e;
        }
      }
      for (int jn = 0; jn < nj; ++jn) {
        h0_(dadr[jn], dadr[jn]) += config_.posture_weight();
        g0_(dadr[jn]) += config_.posture_weight() * (robot_.init_pos()[jn] - d->qpos[qadr[jn]]);
      }
      h0_.diagonal().array() += config_.ik_damping();

      // Solve; joints whose step would leave the range are held at the
      // limit (dq_j = limit - q_j) and the others re-solved, up to 4 rounds.
      std::fill(locked_.begin(), locked_.end(), 0);
      for (int round = 0; round < 4; ++round) {
        h_ = h0_;
        g_ = g0_;
        for (int v = 0; v < nv_; ++v) {
          if (locked_[v]) g_.noalias() -= h0_.col(v) * lock_value_[v];
        }
        for (int v = 0; v < nv_; ++v) {
          if (!locked_[v]) continue;
          h_.row(v).setZero();
          h_.col(v).setZero();
          h_(v, v) = 1.0;
          g_(v) = lock_value_[v];
        }
        llt_.compute(h_);
        dq_ = llt_.solve(g_);
        bool more = false;
        for (int jn = 0; jn < nj; ++jn) {
          const int v = dadr[jn];
          if (locked_[v]) continue;
          const double q = d->qpos[qadr[jn]];
          if (q + dq_(v) < lo[jn] || q + dq_(v) > hi[jn]) {
            locked_[v] = 1;
            lock_value_[v] = Clamp(q + dq_(v), lo[jn], hi[jn]) - q;
            more = true;
          }
        }
        if (!more) break;
      }
      mj_integratePos(m_, d->qpos, dq_.data(), 1.0);
      for (int jn = 0; jn < nj; ++jn) d->qpos[qadr[jn]] = Clamp(d->qpos[qadr[jn]], lo[jn], hi[jn]);
      if (dq_.cwiseAbs().maxCoeff() < kStepTolerance) {
        ++it;
        break;
      }
    }
    return it;
  }

  // The objective Solve minimizes (without damping) at d->qpos; runs
  // mj_kinematics. *worst_position (may be null) gets the index of the
  // position task with the largest error and *worst_error_m that error.
  double Cost(mjData* d, const std::vector<PositionTask>& positions, const std::vector<OrientationTask>& rotations,
              const std::vector<GroundTask>& grounds, int* worst_position, double* worst_error_m) const {
    mj_kinematics(m_, d);
    double cost = 0, worst = -1;
    for (size_t k = 0; k < positions.size(); ++k) {
      const PositionTask& t = positions[k];
      const Vec3 e = t.target - Vec3From(d->xpos + 3 * t.body);
      cost += e.cwiseAbs2().dot(t.weight);
      const double norm = (e.array() * (t.weight.array() > 0).cast<double>()).matrix().norm();
      if (norm > worst) {
        worst = norm;
        if (worst_position != nullptr) *worst_position = static_cast<int>(k);
      }
    }
    for (const OrientationTask& t : rotations) {
      const double* r = d->xmat + 9 * t.body;
      const double tilt = std::acos(Clamp(r[8], -1.0, 1.0));
      const double angle = t.tilt_only ? tilt : QuatAngle(t.target.conjugate() * QuatFromWxyz(d->xquat + 4 * t.body));
      cost += t.weight * angle * angle;
    }
    for (const GroundTask& t : grounds) {
      const double e = t.z - LowestPointOf(m_, d, *t.geoms).z();
      cost += t.weight * e * e;
    }
    for (int jn = 0; jn < robot_.num_joints(); ++jn) {
      const double e = robot_.init_pos()[jn] - d->qpos[robot_.joint_qpos_adr()[jn]];
      cost += config_.posture_weight() * e * e;
    }
    if (worst_error_m != nullptr) *worst_error_m = worst;
    return cost;
  }

 private:
  const RobotModel& robot_;
  const mjModel* m_;
  const config::RetargetConfig& config_;
  const int nv_;
  MatX h_, h0_;
  VecX g_, g0_, dq_;
  std::vector<double> jac_;
  Eigen::LLT<MatX> llt_;
  std::vector<char> locked_;
  std::vector<double> lock_value_;
};

// Everything about the targets that does not change from frame to frame.
struct TargetModel {
  std::vector<Pair> pairs;
  int source_root = 0;
  double scale = 1.0;
  // Leg: the hip pair of each side and the robot's hip in the root frame.
  int hip_pair[2] = {-1, -1};
  Vec3 robot_hip_local[2] = {Vec3::Zero(), Vec3::Zero()};
  std::vector<int> order;  // chained pairs, parents first
  // Right-multiplies the source root joint's rotation (RetargetConfig
  // root_frame; identity for ROOT_JOINT).
  Quat root_frame = Quat::Identity();
};

// Mean over frames of |p_a - p_b| for two source joints.
double MeanSourceDistance(const HumanMotion& h, int a, int b) {
  double sum = 0;
  for (int f = 0; f < h.num_frames; ++f) sum += (Vec3From(h.Position(f, a)) - Vec3From(h.Position(f, b))).norm();
  return sum / h.num_frames;
}

TargetModel BuildTargetModel(const RobotModel& robot, const HumanMotion& human,
                             const config::RetargetConfig& config, const std::string& where, mjData* d) {
  const mjModel* m = robot.model();
  TargetModel tm;
  const int root_body = robot.root_body_id();
  const auto& feet = robot.foot_body_ids();

  // Robot reference pose: init joints, root at the origin, upright.
  const double origin[3] = {0, 0, 0}, identity[4] = {1, 0, 0, 0};
  mju_copy(d->qpos, m->qpos0, m->nq);
  WriteRobotQpos(robot, origin, identity, robot.init_pos().data(), d);
  mj_kinematics(m, d);
  auto robot_pos = [&](int body) { return Vec3From(d->xpos + 3 * body); };

  for (int i = 0; i < config.pairs_size(); ++i) {
    const auto& c = config.pairs(i);
    Pair p;
    p.source = human.JointIndex(c.source());
    if (p.source < 0) {
      ThrowError("{}: field pairs[{}].source: '{}' is not a joint of motion '{}' ({} joints)", where, i, c.source(),
                 human.name, human.num_joints());
    }
    p.body = mj_name2id(m, mjOBJ_BODY, c.robot_body().c_str());
    if (p.body < 0) {
      ThrowError("{}: field pairs[{}].robot_body: '{}' is not a body of robot '{}' ({})", where, i, c.robot_body(),
                 robot.name(), robot.mjcf_path());
    }
    p.weight = c.weight();
    if (c.offset_m_size() == 3) p.offset = Vec3(c.offset_m(0), c.offset_m(1), c.offset_m(2));
    p.root = p.body == root_body;
    for (int s = 0; s < 2 && !p.root; ++s) {
      if (IsAncestorOrSelf(m, p.body, feet[s]) || IsAncestorOrSelf(m, feet[s], p.body)) p.side = s;
    }
    for (int j = p.source; human.parents[j] >= 0; j = human.parents[j]) ++p.depth;
    tm.pairs.push_back(p);
  }

  // Source root: the configured joint, else the root pair's, else joint 0.
  tm.source_root = 0;
  if (!config.source_root().empty()) {
    tm.source_root = human.JointIndex(config.source_root());
    if (tm.source_root < 0) {
      ThrowError("{}: field source_root: '{}' is not a joint of motion '{}'", where, config.source_root(),
                 human.name);
    }
  } else {
    for (const Pair& p : tm.pairs) {
      if (p.root) tm.source_root = p.source;
    }
  }

  // Hip pair of each side: the leg pair with the shallowest robot body.
  for (size_t k = 0; k < tm.pairs.size(); ++k) {
    const Pair& p = tm.pairs[k];
    if (p.side < 0) continue;
    int& hip = tm.hip_pair[p.side];
    if (hip < 0 || BodyDepth(m, p.body) < BodyDepth(m, tm.pairs[hip].body)) hip = static_cast<int>(k);
  }
  for (int s = 0; s < 2; ++s) {
    if (tm.hip_pair[s] >= 0) tm.robot_hip_local[s] = robot_pos(tm.pairs[tm.hip_pair[s]].body) - robot_pos(root_body);
  }

  // Scale: robot / source leg length, from the hip pair down to the foot
  // (pairs on the root-to-foot path, by robot depth), both sides averaged.
  if (config.scale() > 0) {
    tm.scale = config.scale();
  } else {
    double robot_len = 0, source_len = 0;
    for (int s = 0; s < 2; ++s) {
      std::vector<int> chain;
      for (size_t k = 0; k < tm.pairs.size(); ++k) {
        if (tm.pairs[k].side == s && IsAncestorOrSelf(m, tm.pairs[k].body, feet[s])) chain.push_back(k);
      }
      std::sort(chain.begin(), chain.end(),
                [&](int a, int b) { return BodyDepth(m, tm.pairs[a].body) < BodyDepth(m, tm.pairs[b].body); });
      for (size_t i = 1; i < chain.size(); ++i) {
        const Pair& a = tm.pairs[chain[i - 1]];
        const Pair& b = tm.pairs[chain[i]];
        robot_len += (robot_pos(a.body) - robot_pos(b.body)).norm();
        source_len += MeanSourceDistance(human, a.source, b.source);
      }
    }
    if (robot_len > 0 && source_len > 1e-9) {
      tm.scale = robot_len / source_len;
    } else {
      // No leg chain: standing root heights at the first frame.
      const double source_h = human.Position(0, tm.source_root)[2];
      if (!(source_h > 1e-6)) {
        ThrowError("{}: field scale: 0 (automatic) needs two mapped leg bodies per foot or a source root above "
                   "the floor; source root '{}' is at z = {} in frame 0",
                   where, human.joint_names[tm.source_root], source_h);
      }
      tm.scale = robot.spec().standing_root_height_m() / source_h;
    }
  }

  // Chained pairs: anchor = nearest mapped source ancestor (else the root),
  // own scale = robot distance / mean source distance.
  for (size_t k = 0; k < tm.pairs.size(); ++k) {
    Pair& p = tm.pairs[k];
    if (p.root || p.side >= 0) continue;
    p.anchor = -1;
    for (int j = human.parents[p.source]; j >= 0 && p.anchor < 0; j = human.parents[j]) {
      if (j == tm.source_root) break;
      for (size_t a = 0; a < tm.pairs.size(); ++a) {
        if (tm.pairs[a].source == j && !tm.pairs[a].root) {
          p.anchor = static_cast<int>(a);
          break;
        }
      }
    }
    const int anchor_body = p.anchor >= 0 ? tm.pairs[p.anchor].body : root_body;
    const int anchor_source = p.anchor >= 0 ? tm.pairs[p.anchor].source : tm.source_root;
    const double source_d = MeanSourceDistance(human, p.source, anchor_source);
    const double robot_d = (robot_pos(p.body) - robot_pos(anchor_body)).norm();
    p.chain_scale = source_d > 1e-6 ? robot_d / source_d : tm.scale;
    tm.order.push_back(static_cast<int>(k));
  }
  std::sort(tm.order.begin(), tm.order.end(), [&](int a, int b) { return tm.pairs[a].depth < tm.pairs[b].depth; });

  if (config.root_frame() == config::RetargetConfig::ROOT_FROM_SKELETON) {
    if (tm.hip_pair[0] < 0 || tm.hip_pair[1] < 0) {
      ThrowError("{}: field root_frame: ROOT_FROM_SKELETON needs a leg pair on each side (the hips)", where);
    }
    // The skeleton's own axes in the root joint's frame, from where its
    // children sit (fixed offsets, so any frame gives them; frame 0 is used):
    // left from the right hip to the left, up towards the root's child on
    // the way to the torso (the shallowest chained pair), forward = left x up.
    const Quat r0 = QuatFromWxyz(human.Rotation(0, tm.source_root)).normalized();
    auto local = [&](int joint) {
      return Vec3(r0.conjugate() * (Vec3From(human.Position(0, joint)) - Vec3From(human.Position(0, tm.source_root))));
    };
    const Vec3 left = local(tm.pairs[tm.hip_pair[0]].source) - local(tm.pairs[tm.hip_pair[1]].source);
    int child = tm.order.empty() ? -1 : tm.pairs[tm.order.front()].source;  // the shallowest chained pair's
    while (child >= 0 && human.parents[child] != tm.source_root) child = human.parents[child];
    if (child < 0) {
      ThrowError("{}: field root_frame: ROOT_FROM_SKELETON needs a mapped torso or head joint below the root '{}'",
                 where, human.joint_names[tm.source_root]);
    }
    const Vec3 up_raw = local(child);
    if (left.norm() < 1e-6 || up_raw.norm() < 1e-6) {
      ThrowError("{}: field root_frame: the hips ('{}', '{}') or the root's child '{}' sit on the root joint, so the "
                 "skeleton's axes cannot be read from them",
                 where, human.joint_names[tm.pairs[tm.hip_pair[0]].source],
                 human.joint_names[tm.pairs[tm.hip_pair[1]].source], human.joint_names[child]);
    }
    const Vec3 l = left.normalized();
    const Vec3 up = (up_raw - up_raw.dot(l) * l).normalized();
    Mat3 axes;
    axes.col(0) = l.cross(up);
    axes.col(1) = l;
    axes.col(2) = up;
    tm.root_frame = Quat(axes).normalized();
  }
  return tm;
}

// Targets of frame f: root position and orientation, then every pair.
// Offsets (heading frame) are part of a pair's target, so pairs chained
// from it move with it.
void FrameTargets(const TargetModel& tm, const HumanMotion& h, int f, std::vector<Vec3>* targets, Vec3* root_pos,
                  Quat* root_quat) {
  const double s = tm.scale;
  const Quat r = (QuatFromWxyz(h.Rotation(f, tm.source_root)) * tm.root_frame).normalized();
  const Quat heading = YawQuat(Yaw(r));
  auto src = [&](int j) { return Vec3From(h.Position(f, j)); };
  const Vec3 src_root = src(tm.source_root);
  // Root: p_root = s * c_src - R c_robot (hip centres coincide).
  Vec3 root = s * src_root;
  Vec3 hip_robot[2], hip_src[2];
  if (tm.hip_pair[0] >= 0 && tm.hip_pair[1] >= 0) {
    hip_src[0] = src(tm.pairs[tm.hip_pair[0]].source);
    hip_src[1] = src(tm.pairs[tm.hip_pair[1]].source);
    root = s * 0.5 * (hip_src[0] + hip_src[1]) - r * (0.5 * (tm.robot_hip_local[0] + tm.robot_hip_local[1]));
  }
  for (const Pair& p : tm.pairs) {
    if (p.root) root += heading * p.offset;
  }
  for (int side = 0; side < 2; ++side) {
    if (tm.hip_pair[side] < 0) continue;
    hip_src[side] = src(tm.pairs[tm.hip_pair[side]].source);
    hip_robot[side] = root + r * tm.robot_hip_local[side];
  }
  for (size_t k = 0; k < tm.pairs.size(); ++k) {
    const Pair& p = tm.pairs[k];
    if (p.root) {
      (*targets)[k] = root;
    } else if (p.side >= 0) {
      // Leg: t = hip_robot + s (p - hip_src) + offset.
      (*targets)[k] = hip_robot[p.side] + s * (src(p.source) - hip_src[p.side]) + heading * p.offset;
    }
  }
  // Chained: t = t_anchor + s_k (p - p_anchor) + offset, parents first.
  for (int k : tm.order) {
    const Pair& p = tm.pairs[k];
    const Vec3 anchor_t = p.anchor >= 0 ? (*targets)[p.anchor] : root;
    const Vec3 anchor_s = p.anchor >= 0 ? src(tm.pairs[p.anchor].source) : src_root;
    (*targets)[k] = anchor_t + p.chain_scale * (src(p.source) - anchor_s) + heading * p.offset;
  }
  *root_pos = root;
  *root_quat = r;
}

// Per-frame foot state: lowest collision point, body origin, horizontal
// body speed (central differences).
struct FeetTrack {
  std::vector<double> low[2], speed[2];
  std::vector<Vec3> pos[2];
};

FeetTrack TrackFeet(const mjModel* m, mjData* d, const std::vector<double>& qpos, int t, int nq,
                    const std::vector<int>& feet, const std::vector<int> (&geoms)[2], double fps) {
  FeetTrack track;
  for (int s = 0; s < 2; ++s) {
    track.low[s].resize(t);
    track.speed[s].assign(t, 0.0);
    track.pos[s].resize(t);
  }
  for (int f = 0; f < t; ++f) {
    mju_copy(d->qpos, &qpos[static_cast<size_t>(f) * nq], nq);
    mj_kinematics(m, d);
    for (int s = 0; s < 2; ++s) {
      track.low[s][f] = LowestPoint(m, d, geoms[s]);
      track.pos[s][f] = Vec3From(d->xpos + 3 * feet[s]);
    }
  }
  for (int s = 0; s < 2; ++s) {
    for (int f = 0; f < t && t > 1; ++f) {
      const int a = std::max(0, f - 1), b = std::min(t - 1, f + 1);
      const Vec3 dp = track.pos[s][b] - track.pos[s][a];
      track.speed[s][f] = std::hypot(dp.x(), dp.y()) * fps / (b - a);
    }
  }
  return track;
}

// [T][2] contact labels: the foot's lowest point within contact_height of
// the ground reference (lowest foot point within +-kGroundWindowS) and its
// body slower than contact_speed horizontally.
std::vector<uint8_t> LabelContacts(const FeetTrack& feet, int t, double fps, double contact_height,
                                   double contact_speed) {
  const int window = std::max(1, static_cast<int>(std::lround(kGroundWindowS * fps)));
  std::vector<uint8_t> contact(static_cast<size_t>(t) * 2, 0);
  for (int f = 0; f < t; ++f) {
    double ground = std::numeric_limits<double>::infinity();
    for (int g = std::max(0, f - window); g <= std::min(t - 1, f + window); ++g) {
      ground = std::min({ground, feet.low[0][g], feet.low[1][g]});
    }
    for (int s = 0; s < 2; ++s) {
      contact[2 * f + s] = (feet.low[s][f] - ground < contact_height && feet.speed[s][f] < contact_speed) ? 1 : 0;
    }
  }
  return contact;
}

// Per-frame root height shift: the lowest contact foot onto z = 0; frames
// without contact interpolate linearly between their neighbours (held at
// the ends; the lowest foot on the floor if nothing is ever in contact);
// never so that any foot point goes below z = 0.
std::vector<double> GroundShift(const FeetTrack& feet, const std::vector<uint8_t>& contact, int t) {
  std::vector<double> lowest(t), shift(t, std::numeric_limits<double>::quiet_NaN());
  for (int f = 0; f < t; ++f) {
    lowest[f] = std::min(feet.low[0][f], feet.low[1][f]);
    double contact_low = std::numeric_limits<double>::infinity();
    for (int s = 0; s < 2; ++s) {
      if (contact[2 * f + s]) contact_low = std::min(contact_low, feet.low[s][f]);
    }
    if (std::isfinite(contact_low)) shift[f] = -contact_low;
  }
  int prev = -1;
  for (int f = 0; f <= t; ++f) {
    if (f < t && std::isnan(shift[f])) continue;
    for (int g = prev + 1; g < f; ++g) {
      if (prev < 0 && f >= t) {
        shift[g] = -lowest[g];
      } else if (prev < 0) {
        shift[g] = shift[f];
      } else if (f >= t) {
        shift[g] = shift[prev];
      } else {
        const double a = static_cast<double>(g - prev) / (f - prev);
        shift[g] = (1 - a) * shift[prev] + a * shift[f];
      }
    }
    prev = f;
  }
  for (int f = 0; f < t; ++f) shift[f] = std::max(shift[f], -lowest[f]);
  return shift;
}

}  // namespace

std::string RetargetQuality::Summary() const {
  return fmt::format(
      "{} frames, scale {:.3f}, mean keypoint error {:.4f} m, max penetration {:.4f} m, max contact float "
      "{:.4f} m, foot skate {:.3f} m/s, joint-limit violations {}, limit hits {}",
      frames, scale, mean_keypoint_error_m, max_penetration_m, max_contact_float_m, foot_skate_mps,
      joint_limit_violations, joint_limit_hits);
}

config::RetargetConfig LoadRetargetConfig(const std::string& path) {
  auto config = LoadTextProto<config::RetargetConfig>(path);
  ValidateConfig(config, path);
  return config;
}

namespace {

// Where `map`'s pairs put the skeleton's hierarchy against the robot's: ""
// if they agree, else the first pair of pairs that does not.
std::string HierarchyMismatch(const HumanMotion& human, const config::RetargetConfig& map, const RobotModel& robot) {
  const mjModel* m = robot.model();
  HEFT_CHECK(static_cast<int>(human.parents.size()) == human.num_joints());
  auto human_above = [&](int a, int b) {  // a is b or one of its ancestors
    for (int j = b; j >= 0; j = human.parents[j]) {
      if (j == a) return true;
    }
    return false;
  };
  // Each pair's robot body and source joint, once (-1: missing; Retarget()
  // names a missing body).
  struct Ids {
    int body, joint;
  };
  std::vector<Ids> ids;
  for (const auto& pair : map.pairs()) {
    ids.push_back({mj_name2id(m, mjOBJ_BODY, pair.robot_body().c_str()), human.JointIndex(pair.source())});
  }
  for (int i = 0; i < map.pairs_size(); ++i) {
    for (int k = 0; k < map.pairs_size(); ++k) {
      const Ids a = ids[i], b = ids[k];
      if (a.body < 0 || a.joint < 0 || b.body < 0 || b.joint < 0 || a.body == b.body || a.joint == b.joint) continue;
      // Both ways: a robot ancestor needs a skeleton ancestor, and a
      // skeleton ancestor a robot one (an arm hung under an ankle).
      const bool robot_above = IsAncestorOrSelf(m, a.body, b.body), skeleton_above = human_above(a.joint, b.joint);
      const auto& upper = map.pairs(i);
      const auto& lower = map.pairs(k);
      if (robot_above && !skeleton_above) {
        return fmt::format("{} is above {} on the robot, but {} is not above {} in the skeleton", upper.robot_body(),
                           lower.robot_body(), upper.source(), lower.source());
      }
      if (skeleton_above && !robot_above) {
        return fmt::format("{} is above {} in the skeleton, but {} is not above {} on the robot", upper.source(),
                           lower.source(), upper.robot_body(), lower.robot_body());
      }
    }
  }
  return "";
}

}  // namespace

config::RetargetConfig PickRetargetConfig(const HumanMotion& human, const std::string& robot_name,
                                          const std::string& maps_dir, std::string* chosen,
                                          const RobotModel* robot) {
  namespace fs = std::filesystem;
  const std::string suffix = "_to_" + robot_name + ".textproto";
  if (!fs::is_directory(maps_dir)) ThrowError("{}: no retarget map directory", maps_dir);
  std::vector<std::string> maps;
  for (const auto& e : fs::directory_iterator(maps_dir)) {
    const std::string f = e.path().filename().string();
    if (f.size() > suffix.size() && f.compare(f.size() - suffix.size(), suffix.size(), suffix) == 0) {
      maps.push_back(e.path().string());
    }
  }
  std::sort(maps.begin(), maps.end());
  std::string known;
  std::vector<std::pair<std::string, config::RetargetConfig>> fits;
  for (const auto& path : maps) {
    config::RetargetConfig rc = LoadRetargetConfig(path);
    if (!rc.robot().empty() && rc.robot() != robot_name) {
      ThrowError("{}: field robot: '{}', but the file name says robot '{}'", path, rc.robot(), robot_name);
    }
    std::vector<std::string> missing;
    auto need = [&](const std::string& joint) {
      if (human.JointIndex(joint) < 0 && std::find(missing.begin(), missing.end(), joint) == missing.end()) {
        missing.push_back(joint);
      }
    };
    if (!rc.source_root().empty()) need(rc.source_root());
    for (const auto& pair : rc.pairs()) need(pair.source());
    for (const auto& joint : rc.skeleton_joints()) need(joint);
    if (missing.empty()) {
      const std::string mismatch = robot != nullptr ? HierarchyMismatch(human, rc, *robot) : "";
      if (mismatch.empty()) {
        fits.emplace_back(path, rc);
      } else {
        known += fmt::format("\n  {} (skeleton '{}'): has every joint it maps, in another tree: {}",
                             fs::path(path).filename().string(), rc.source_skeleton(), mismatch);
      }
      continue;
    }
    std::string lacks;
    for (size_t i = 0; i < missing.size() && i < 4; ++i) lacks += (i ? ", " : "") + missing[i];
    if (missing.size() > 4) lacks += fmt::format(", ... ({} in all)", missing.size());
    known += fmt::format("\n  {} (skeleton '{}'): lacks {}", fs::path(path).filename().string(),
                         rc.source_skeleton(), lacks);
  }
  if (fits.size() > 1) {
    std::string names;
    for (const auto& [path, rc] : fits) names += "\n  " + fs::path(path).filename().string();
    ThrowError("motion '{}': {} retarget maps in {} fit its skeleton, so which one is meant is unclear:{}\nPass one "
               "with --config (heft motion import: --retarget-config).",
               human.name, fits.size(), maps_dir, names);
  }
  if (fits.size() == 1) {
    if (chosen != nullptr) *chosen = fits[0].first;
    return fits[0].second;
  }
  std::string joints;
  for (int j = 0; j < human.num_joints(); ++j) joints += (j ? " " : "") + human.joint_names[j];
  ThrowError(
      "motion '{}': no retarget map in {} fits its skeleton ({} joints: {}). The maps heft knows for robot '{}':{}"
      "\nWrite one for this skeleton (RetargetConfig, docs/motion_library.md; start from a map above) and pass it "
      "with --config (heft motion import: --retarget-config).",
      human.name, maps_dir, human.num_joints(), joints, robot_name, known.empty() ? "\n  (none)" : known);
}

Clip Retarget(const RobotModel& robot, const HumanMotion& human, const config::RetargetConfig& config,
              RetargetQuality* quality, const std::function<void(int, int)>& progress) {
  const std::string where = ConfigName(config);
  ValidateConfig(config, where);
  if (!config.robot().empty() && config.robot() != robot.name()) {
    ThrowError("{}: field robot: '{}', but retargeting onto robot '{}'", where, config.robot(), robot.name());
  }
  const int t = human.num_frames;
  if (t < 1) ThrowError("{}: motion '{}' has no frames", where, human.name);
  if (human.positions.size() != static_cast<size_t>(t) * human.num_joints() * 3 ||
      human.rotations.size() != static_cast<size_t>(t) * human.num_joints() * 4 ||
      static_cast<int>(human.parents.size()) != human.num_joints()) {
    ThrowError("{}: motion '{}': positions/rotations/parents sizes do not match {} frames x {} joints", where,
               human.name, t, human.num_joints());
  }

  const mjModel* m = robot.model();
  const std::unique_ptr<mjData, void (*)(mjData*)> data(mj_makeData(m), mj_deleteData);
  mjData* d = data.get();
  const TargetModel tm = BuildTargetModel(robot, human, config, where, d);
  const int np = static_cast<int>(tm.pairs.size());
  const int nj = robot.num_joints();
  const int nq = m->nq;
  const auto& qadr = robot.joint_qpos_adr();
  const int radr = robot.root_qpos_adr();
  const auto& feet = robot.foot_body_ids();

  // Feet and their collision geoms.
  std::vector<int> foot_geoms[2] = {CollisionGeoms(m, feet[0]), CollisionGeoms(m, feet[1])};
  for (int s = 0; s < 2; ++s) {
    if (foot_geoms[s].empty()) {
      ThrowError("{}: foot body '{}' of robot '{}' has no collision geoms to put on the ground", where,
                 mj_id2name(m, mjOBJ_BODY, feet[s]), robot.name());
    }
  }

  // Targets of every frame.
  std::vector<Vec3> targets(static_cast<size_t>(t) * np);
  std::vector<Quat> root_quat(t);
  std::vector<Vec3> root_pos(t);
  {
    std::vector<Vec3> frame(np);
    for (int f = 0; f < t; ++f) {
      FrameTargets(tm, human, f, &frame, &root_pos[f], &root_quat[f]);
      std::copy(frame.begin(), frame.end(), targets.begin() + static_cast<size_t>(f) * np);
    }
  }
  // Pair tasks of frame f, targets raised by dz. With `contact` (pass 2),
  // pairs on a contact foot or below it keep only their xy weight: the
  // contact task decides their height.
  auto pair_tasks = [&](int f, double dz, const uint8_t* contact, std::vector<PositionTask>* out) {
    out->clear();
    for (int k = 0; k < np; ++k) {
      const Pair& p = tm.pairs[k];
      if (p.weight <= 0) continue;
      PositionTask task;
      task.body = p.body;
      task.target = targets[static_cast<size_t>(f) * np + k] + Vec3(0, 0, dz);
      task.weight = Vec3::Constant(p.weight);
      if (contact != nullptr && p.side >= 0 && contact[p.side] && IsAncestorOrSelf(m, feet[p.side], p.body)) {
        task.weight.z() = 0.0;
      }
      out->push_back(task);
    }
  };
  KeypointIk ik(robot, config);
  std::vector<PositionTask> positions;
  std::vector<OrientationTask> rotations;
  std::vector<GroundTask> grounds;

  // Pass 1: keypoints and root orientation, warm-started frame to frame.
  std::vector<double> qpos1(static_cast<size_t>(t) * nq);
  std::vector<double> saved(nq);

  for (int f = 0; f < t; ++f) {
    if (f == 0) {
      mju_copy(d->qpos, m->qpos0, nq);
      double rp[3] = {root_pos[0].x(), root_pos[0].y(), root_pos[0].z()}, rq[4];
      QuatToWxyz(root_quat[0], rq);
      WriteRobotQpos(robot, rp, rq, robot.init_pos().data(), d);
    }
    pair_tasks(f, 0.0, nullptr, &positions);
    rotations.assign(1, OrientationTask{robot.root_body_id(), root_quat[f], kRootOrientationWeight, false});
    ik.Solve(d, positions, rotations, grounds,
             f == 0 ? kFirstFrameIterationFactor * config.ik_iterations() : config.ik_iterations());
    mju_normalize4(d->qpos + radr + 3);
    // Escape a wrong branch (e.g. an arm folded over a limit): reset the
    // worst pair's chain to the init pose, solve again, keep the better.
    int worst = -1;
    double worst_error = 0;
    const double cost = ik.Cost(d, positions, rotations, grounds, &worst, &worst_error);
    if (worst >= 0 && worst_error > kReseedErrorM) {
      std::copy(d->qpos, d->qpos + nq, saved.begin());
      for (int j = 0; j < nj; ++j) {
        if (IsAncestorOrSelf(m, m->jnt_bodyid[robot.joint_ids()[j]], positions[worst].body)) {
          d->qpos[qadr[j]] = robot.init_pos()[j];
        }
      }
      ik.Solve(d, positions, rotations, grounds, kReseedIterationFactor * config.ik_iterations());
      mju_normalize4(d->qpos + radr + 3);
      if (ik.Cost(d, positions, rotations, grounds, nullptr, nullptr) >= cost) {
        std::copy(saved.begin(), saved.end(), d->qpos);
      }
    }
    std::copy(d->qpos, d->qpos + nq, qpos1.begin() + static_cast<size_t>(f) * nq);
    if (progress) progress(f + 1, 2 * t);
  }

  // Contact labels and the ground shift from pass 1.
  FeetTrack feet1 = TrackFeet(m, d, qpos1, t, nq, feet, foot_geoms, human.fps);
  const std::vector<uint8_t> contact =
      LabelContacts(feet1, t, human.fps, config.contact_height_m(), config.contact_speed_mps());
  const std::vector<double> shift1 = GroundShift(feet1, contact, t);

  // Contact segments: the foot's xy held at the segment's mean, re-anchored
  // when pass 1 wanders more than kLockRadiusM from the segment start.
  std::vector<Vec3> anchor[2] = {std::vector<Vec3>(t), std::vector<Vec3>(t)};
  for (int s = 0; s < 2; ++s) {
    int f = 0;
    while (f < t) {
      if (!contact[2 * f + s]) {
        ++f;
        continue;
      }
      const int a = f;
      Vec3 sum = Vec3::Zero();
      while (f < t && contact[2 * f + s] &&
             (feet1.pos[s][f] - feet1.pos[s][a]).head<2>().norm() < kLockRadiusM) {
        sum += feet1.pos[s][f];
        ++f;
      }
      const Vec3 mean = sum / (f - a);
      for (int g = a; g < f; ++g) anchor[s][g] = mean;
    }
  }

  // Pass 2: targets moved onto the floor by the pass-1 shift; contact feet
  // flat, sole on z = 0, xy at the segment anchor; the kLockBlendFrames
  // frames around a segment pulled toward its anchor with fading weight.
  std::vector<double> qpos2(static_cast<size_t>(t) * nq);
  int limit_hits = 0;
  for (int f = 0; f < t; ++f) {
    std::copy(qpos1.begin() + static_cast<size_t>(f) * nq, qpos1.begin() + static_cast<size_t>(f + 1) * nq, d->qpos);
    d->qpos[radr + 2] += shift1[f];
    pair_tasks(f, shift1[f], &contact[2 * f], &positions);
    rotations.assign(1, OrientationTask{robot.root_body_id(), root_quat[f], kRootOrientationWeight, false});
    grounds.clear();
    for (int s = 0; s < 2; ++s) {
      if (contact[2 * f + s]) {
        positions.push_back(PositionTask{feet[s], anchor[s][f], Vec3(kFootLockWeight, kFootLockWeight, 0.0)});
        rotations.push_back(OrientationTask{feet[s], Quat::Identity(), kFootFlatWeight, true});
        grounds.push_back(GroundTask{feet[s], &foot_geoms[s], 0.0, kFootGroundWeight});
        continue;
      }
      for (int b = 1; b <= kLockBlendFrames; ++b) {
        const int g = f - b >= 0 && contact[2 * (f - b) + s] ? f - b : (f + b < t && contact[2 * (f + b) + s] ? f + b : -1);
        if (g < 0) continue;
        const double w = kFootLockWeight * (1.0 - static_cast<double>(b) / (kLockBlendFrames + 1));
        positions.push_back(PositionTask{feet[s], anchor[s][g], Vec3(w, w, 0.0)});
        break;
      }
    }
    ik.Solve(d, positions, rotations, grounds, config.ik_iterations());
    mju_normalize4(d->qpos + radr + 3);
    for (int j = 0; j < nj; ++j) {
      const double q = d->qpos[qadr[j]];
      if (q <= robot.joint_lower()[j] + 1e-9 || q >= robot.joint_upper()[j] - 1e-9) ++limit_hits;
    }
    std::copy(d->qpos, d->qpos + nq, qpos2.begin() + static_cast<size_t>(f) * nq);
    if (progress) progress(t + f + 1, 2 * t);
  }

  // Final shift: exact contact, never below the floor.
  const FeetTrack feet2 = TrackFeet(m, d, qpos2, t, nq, feet, foot_geoms, human.fps);
  const std::vector<double> shift2 = GroundShift(feet2, contact, t);

  // Output clip at the human motion's rate.
  Clip clip;
  clip.name = human.name;
  clip.fps = human.fps;
  clip.joint_names = robot.joint_names();
  clip.body_names = robot.keypoint_names();
  clip.Allocate(t);
  for (int f = 0; f < t; ++f) {
    const double* q = &qpos2[static_cast<size_t>(f) * nq];
    for (int i = 0; i < 3; ++i) clip.root_pos[3 * f + i] = q[radr + i];
    clip.root_pos[3 * f + 2] += shift2[f];
    for (int i = 0; i < 4; ++i) clip.root_quat[4 * f + i] = q[radr + 3 + i];
    for (int j = 0; j < nj; ++j) clip.joint_pos[static_cast<size_t>(f) * nj + j] = q[qadr[j]];
  }
  ClipKinematicsOptions kin;
  kin.contact_height_m = config.contact_height_m();
  kin.contact_speed_mps = config.contact_speed_mps();
  ComputeClipKinematics(robot, &clip, kin);
  clip.foot_contact = contact;

  // Quality, measured on the output clip; targets moved by the same total
  // per-frame ground shift as the robot.
  if (quality != nullptr) {
    RetargetQuality qa;
    qa.frames = t;
    qa.scale = tm.scale;
    qa.joint_limit_hits = limit_hits;
    std::vector<double> out_qpos(static_cast<size_t>(t) * nq);
    double error_sum = 0;
    for (int f = 0; f < t; ++f) {
      mju_copy(d->qpos, &qpos2[static_cast<size_t>(f) * nq], nq);
      WriteRobotQpos(robot, &clip.root_pos[3 * f], &clip.root_quat[4 * f],
                     &clip.joint_pos[static_cast<size_t>(f) * nj], d);
      std::copy(d->qpos, d->qpos + nq, out_qpos.begin() + static_cast<size_t>(f) * nq);
      mj_kinematics(m, d);
      const Vec3 dz(0, 0, shift1[f] + shift2[f]);
      for (int k = 0; k < np; ++k) {
        error_sum += (Vec3From(d->xpos + 3 * tm.pairs[k].body) - targets[static_cast<size_t>(f) * np + k] - dz).norm();
      }
      for (int j = 0; j < nj; ++j) {
        const double q = clip.joint_pos[static_cast<size_t>(f) * nj + j];
        if (q < robot.joint_lower()[j] || q > robot.joint_upper()[j]) ++qa.joint_limit_violations;
      }
    }
    const FeetTrack out = TrackFeet(m, d, out_qpos, t, nq, feet, foot_geoms, human.fps);
    double skate_sum = 0;
    int skate_count = 0;
    for (int f = 0; f < t; ++f) {
      for (int s = 0; s < 2; ++s) {
        qa.max_penetration_m = std::max(qa.max_penetration_m, -out.low[s][f]);
        if (!contact[2 * f + s]) continue;
        qa.max_contact_float_m = std::max(qa.max_contact_float_m, out.low[s][f]);
        skate_sum += out.speed[s][f];
        ++skate_count;
      }
    }
    qa.mean_keypoint_error_m = error_sum / (static_cast<double>(t) * np);
    qa.foot_skate_mps = skate_count > 0 ? skate_sum / skate_count : 0.0;
    *quality = qa;
  }
  return clip;
}

struct OnlineRetargeter::Impl {
  Impl(std::shared_ptr<const RobotModel> r, const config::RetargetConfig& c)
      : robot(std::move(r)), config(c), ik(*robot, config), data(mj_makeData(robot->model())) {
    joints.assign(robot->num_joints(), 0.0);
  }
  ~Impl() { mj_deleteData(data); }

  std::shared_ptr<const RobotModel> robot;
  config::RetargetConfig config;  // ik_damping and posture_weight (KeypointIk keeps a reference)
  KeypointIk ik;
  mjData* data;
  int iterations = 6;
  bool fresh = true;
  std::vector<PositionTask> positions;
  std::vector<OrientationTask> rotations;
  std::vector<double> joints;
};

namespace {

config::RetargetConfig OnlineIkConfig(const OnlineRetargetOptions& o) {
  if (o.iterations < 1) ThrowError("online retarget: iterations {}: expected >= 1", o.iterations);
  if (!(o.damping >= 0) || !std::isfinite(o.damping)) {
    ThrowError("online retarget: damping {}: expected finite and >= 0", o.damping);
  }
  if (!(o.posture_weight >= 0) || !std::isfinite(o.posture_weight)) {
    ThrowError("online retarget: posture_weight {}: expected finite and >= 0", o.posture_weight);
  }
  config::RetargetConfig c;
  c.set_ik_damping(o.damping);
  c.set_posture_weight(o.posture_weight);
  return c;
}

}  // namespace

OnlineRetargeter::OnlineRetargeter(std::shared_ptr<const RobotModel> robot, const OnlineRetargetOptions& options)
    : impl_(std::make_unique<Impl>(std::move(robot), OnlineIkConfig(options))) {
  impl_->iterations = options.iterations;
  Reset();
}

OnlineRetargeter::~OnlineRetargeter() = default;

void OnlineRetargeter::Reset() {
  const RobotModel& r = *impl_->robot;
  mj_resetData(r.model(), impl_->data);
  double* root = impl_->data->qpos + r.root_qpos_adr();
  root[0] = root[1] = 0.0;
  root[2] = r.spec().standing_root_height_m() > 0 ? r.spec().standing_root_height_m() : root[2];
  root[3] = 1.0;
  root[4] = root[5] = root[6] = 0.0;
  for (int j = 0; j < r.num_joints(); ++j) impl_->data->qpos[r.joint_qpos_adr()[j]] = r.init_pos()[j];
  impl_->fresh = true;
}

int OnlineRetargeter::Solve(const std::vector<TrackerTarget>& targets) {
  Impl& m = *impl_;
  const RobotModel& r = *m.robot;
  m.positions.clear();
  m.rotations.clear();
  for (const TrackerTarget& t : targets) {
    HEFT_CHECK(t.body > 0 && t.body < r.model()->nbody, "tracker body {}", t.body);
    PositionTask p;
    p.body = t.body;
    p.target = Vec3(t.pos[0], t.pos[1], t.pos[2]);
    p.weight = Vec3::Constant(t.position_weight);
    m.positions.push_back(p);
    if (t.has_orientation && t.orientation_weight > 0) {
      OrientationTask o;
      o.body = t.body;
      o.target = QuatFromWxyz(t.quat);
      o.weight = t.orientation_weight;
      m.rotations.push_back(o);
    }
  }
  if (m.fresh) {
    // Start at the root target (the pelvis, when tracked) so the first
    // solve does not have to walk the whole body there.
    for (const TrackerTarget& t : targets) {
      if (t.body != r.root_body_id()) continue;
      double* root = m.data->qpos + r.root_qpos_adr();
      for (int c = 0; c < 3; ++c) root[c] = t.pos[c];
      if (t.has_orientation) {
        for (int c = 0; c < 4; ++c) root[3 + c] = t.quat[c];
      }
    }
  }
  const int iterations = m.fresh ? 5 * m.iterations : m.iterations;
  m.fresh = false;
  const int used = m.ik.Solve(m.data, m.positions, m.rotations, {}, iterations);
  for (int j = 0; j < r.num_joints(); ++j) m.joints[j] = m.data->qpos[r.joint_qpos_adr()[j]];
  return used;
}

const double* OnlineRetargeter::root_pos() const { return impl_->data->qpos + impl_->robot->root_qpos_adr(); }
const double* OnlineRetargeter::root_quat() const { return impl_->data->qpos + impl_->robot->root_qpos_adr() + 3; }
const double* OnlineRetargeter::joint_pos() const { return impl_->joints.data(); }

}  // namespace heft

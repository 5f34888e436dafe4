#include "heft/eval/metrics.h"

#include <cmath>

#include "heft/common/error.h"
#include "heft/common/math.h"

namespace heft {
namespace {

void Append(std::vector<double>* out, const double* v, int n) { out->insert(out->end(), v, v + n); }

// R^T v for a w x y z root quaternion.
Vec3 ToBody(const double* quat_wxyz, const double* v) {
  return QuatFromWxyz(quat_wxyz).normalized().conjugate() * Vec3From(v);
}

}  // namespace

void RolloutTrace::AddFrame(const double* rp, const double* rq, const double* rv, const double* rw, const double* kp,
                            const double* frp, const double* frq, const double* frv, const double* frw,
                            const double* fkp) {
  Append(&root_pos, rp, 3);
  Append(&root_quat, rq, 4);
  Append(&root_lin_vel, rv, 3);
  Append(&root_ang_vel, rw, 3);
  Append(&keypoint_pos, kp, 3 * num_keypoints);
  Append(&ref_root_pos, frp, 3);
  Append(&ref_root_quat, frq, 4);
  Append(&ref_root_lin_vel, frv, 3);
  Append(&ref_root_ang_vel, frw, 3);
  Append(&ref_keypoint_pos, fkp, 3 * num_keypoints);
}

void RolloutTrace::AddPlayback(const double* jp, const double* force, const double* ref_jp) {
  Append(&joint_pos, jp, num_joints);
  Append(&wrist_force, force, 6);
  if (ref_jp != nullptr) Append(&ref_joint_pos, ref_jp, num_joints);
}

void RolloutTrace::Validate() const {
  const size_t frames = root_pos.size() / 3;
  if (frames == 0 || root_pos.size() % 3 != 0) {
    ThrowError("rollout '{}' segment {}: root_pos has {} values: expected frame 0 and whole frames of 3", motion,
               segment, root_pos.size());
  }
  if (num_keypoints < 0) ThrowError("rollout '{}': num_keypoints {}: expected >= 0", motion, num_keypoints);
  const struct {
    const char* name;
    const std::vector<double>& v;
    size_t per_frame;
  } arrays[] = {{"root_quat", root_quat, 4},         {"root_lin_vel", root_lin_vel, 3},
                {"root_ang_vel", root_ang_vel, 3},   {"keypoint_pos", keypoint_pos, 3u * num_keypoints},
                {"ref_root_pos", ref_root_pos, 3},   {"ref_root_quat", ref_root_quat, 4},
                {"ref_root_lin_vel", ref_root_lin_vel, 3}, {"ref_root_ang_vel", ref_root_ang_vel, 3},
                {"ref_keypoint_pos", ref_keypoint_pos, 3u * num_keypoints}};
  for (const auto& a : arrays) {
    if (a.v.size() != frames * a.per_frame) {
      ThrowError("rollout '{}' segment {}: {} has {} values: expected {} frames x {}", motion, segment, a.name,
                 a.v.size(), frames, a.per_frame);
    }
  }
  if (num_joints < 0) ThrowError("rollout '{}': num_joints {}: expected >= 0", motion, num_joints);
  const struct {
    const char* name;
    const std::vector<double>& v;
    size_t per_frame;
  } playback[] = {{"joint_pos", joint_pos, static_cast<size_t>(num_joints)},
                  {"wrist_force", wrist_force, 6},
                  {"ref_joint_pos", ref_joint_pos, static_cast<size_t>(num_joints)}};
  for (const auto& a : playback) {
    if (!a.v.empty() && a.v.size() != frames * a.per_frame) {
      ThrowError("rollout '{}' segment {}: {} has {} values: expected none or {} frames x {}", motion, segment,
                 a.name, a.v.size(), frames, a.per_frame);
    }
  }
  if (!(control_dt_s >= 0) || !std::isfinite(control_dt_s)) {
    ThrowError("rollout '{}' segment {}: control_dt_s {}: expected a finite period >= 0 (0 = unknown)", motion,
               segment, control_dt_s);
  }
  if (completed && static_cast<int>(frames) - 1 != horizon) {
    ThrowError("rollout '{}' segment {}: completed with {} frames: expected the horizon {}", motion, segment,
               frames - 1, horizon);
  }
}

double FinalRootErrorXy(const RolloutTrace& r) {
  const size_t t = 3 * static_cast<size_t>(r.evaluated_frames());
  // (p_T - p_0)_xy - (p^_T - p^_0)_xy.
  const double dx = (r.root_pos[t] - r.root_pos[0]) - (r.ref_root_pos[t] - r.ref_root_pos[0]);
  const double dy = (r.root_pos[t + 1] - r.root_pos[1]) - (r.ref_root_pos[t + 1] - r.ref_root_pos[1]);
  return std::hypot(dx, dy);
}

RolloutSums SumRollout(const RolloutTrace& r) {
  r.Validate();
  RolloutSums s;
  s.frames = r.evaluated_frames();
  const int nk = r.num_keypoints;
  // Frames t = 1..T_i (frame 0 is the reset state).
  for (int t = 1; t <= s.frames; ++t) {
    for (int j = 0; j < nk; ++j) {
      const size_t k = (static_cast<size_t>(t) * nk + j) * 3;
      s.keypoint_error_sum += (Vec3From(&r.keypoint_pos[k]) - Vec3From(&r.ref_keypoint_pos[k])).norm();
    }
    const size_t q = 4 * static_cast<size_t>(t), v = 3 * static_cast<size_t>(t);
    const Quat rq = QuatFromWxyz(&r.root_quat[q]).conjugate(), fq = QuatFromWxyz(&r.ref_root_quat[q]).conjugate();
    const Vec3 rp = Vec3From(&r.root_pos[v]), fp = Vec3From(&r.ref_root_pos[v]);
    for (int j = 0; j < nk; ++j) {
      const size_t k = (static_cast<size_t>(t) * nk + j) * 3;
      s.local_keypoint_error_sum +=
          (rq * (Vec3From(&r.keypoint_pos[k]) - rp) - fq * (Vec3From(&r.ref_keypoint_pos[k]) - fp)).norm();
    }
    s.lin_vel_error_sum +=
        (ToBody(&r.root_quat[q], &r.root_lin_vel[v]) - ToBody(&r.ref_root_quat[q], &r.ref_root_lin_vel[v])).norm();
    s.ang_vel_error_sum +=
        (ToBody(&r.root_quat[q], &r.root_ang_vel[v]) - ToBody(&r.ref_root_quat[q], &r.ref_root_ang_vel[v])).norm();
  }
  s.final_xy_error = FinalRootErrorXy(r);
  // Joint accelerations at frames 1..T_i - 1 (both neighbours recorded).
  if (r.control_dt_s > 0 && r.num_joints > 0) {
    const double inv_dt2 = 1.0 / (r.control_dt_s * r.control_dt_s);
    auto accumulate = [&](const std::vector<double>& q, double* sum, long long* terms) {
      if (q.empty()) return;
      const size_t nj = static_cast<size_t>(r.num_joints);
      for (int t = 1; t < s.frames; ++t) {
        const double* prev = &q[(t - 1) * nj];
        const double* now = &q[t * nj];
        const double* next = &q[(t + 1) * nj];
        for (size_t l = 0; l < nj; ++l) *sum += std::abs(next[l] - 2.0 * now[l] + prev[l]) * inv_dt2;
        *terms += static_cast<long long>(nj);
      }
    };
    accumulate(r.joint_pos, &s.joint_acc_sum, &s.joint_acc_terms);
    accumulate(r.ref_joint_pos, &s.ref_joint_acc_sum, &s.ref_joint_acc_terms);
  }
  return s;
}

double MeanJointAcc(double sum, long long terms) { return terms > 0 ? sum / static_cast<double>(terms) : -1.0; }

EvalMetrics ComputeMetrics(const std::vector<RolloutTrace>& rollouts) {
  EvalMetrics m;
  double keypoint = 0, local_keypoint = 0, lin = 0, ang = 0, xy = 0, acc = 0, ref_acc = 0;
  long long keypoint_terms = 0, acc_terms = 0, ref_acc_terms = 0;
  for (const RolloutTrace& r : rollouts) {
    const RolloutSums s = SumRollout(r);
    ++m.rollouts;
    if (r.completed) ++m.successes;
    m.frames += s.frames;
    keypoint += s.keypoint_error_sum;
    local_keypoint += s.local_keypoint_error_sum;
    keypoint_terms += static_cast<long long>(s.frames) * r.num_keypoints;
    lin += s.lin_vel_error_sum;
    ang += s.ang_vel_error_sum;
    xy += s.final_xy_error;
    acc += s.joint_acc_sum;
    acc_terms += s.joint_acc_terms;
    ref_acc += s.ref_joint_acc_sum;
    ref_acc_terms += s.ref_joint_acc_terms;
  }
  if (m.rollouts == 0) return m;
  m.success = static_cast<double>(m.successes) / m.rollouts;
  m.final_xy_error_m = xy / m.rollouts;
  if (keypoint_terms > 0) {
    m.mpjpe_m = keypoint / keypoint_terms;
    m.mpjpe_local_m = local_keypoint / keypoint_terms;
  }
  if (m.frames > 0) {
    m.root_lin_vel_error_mps = lin / m.frames;
    m.root_ang_vel_error_radps = ang / m.frames;
  }
  m.joint_acc_radps2 = MeanJointAcc(acc, acc_terms);
  m.ref_joint_acc_radps2 = MeanJointAcc(ref_acc, ref_acc_terms);
  return m;
}

}  // namespace heft

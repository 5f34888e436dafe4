#include "heft/motion/splits.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "heft/common/error.h"
#include "heft/common/rng.h"

namespace heft {
namespace {

// rms(x) = sqrt(mean_f x_f^2); 0 for an empty series.
double Rms(const std::vector<double>& x) {
  if (x.empty()) return 0.0;
  double sum = 0.0;
  for (double v : x) sum += v * v;
  return std::sqrt(sum / static_cast<double>(x.size()));
}

// 95th percentile of a per-frame series; 0 for an empty series.
double P95(const std::vector<double>& x) { return x.empty() ? 0.0 : Percentile(x, 95.0); }

}  // namespace

// Per-frame series, over the clip's T frames at its fps (dt = 1 / fps):
//   v_xy,f = |(vx, vy)|, v_root,f = |v| from root_lin_vel;
//   a_root,k = |v_{k+1} - v_k| / dt for k = 0..T-2 (forward differences);
//   dz = max_f z_f - min_f z_f; v_z^max = max_f |vz_f|;
//   yaw rate psi_dot_f = |root_ang_vel_z,f| (world z);
//   qd_f = sqrt(mean_j qd_fj^2) (RMS over joints at frame f), so
//     rms(qd) = sqrt(mean_f qd_f^2) is the RMS over all (frame, joint) entries;
//   qdd_k = sqrt(mean_j ((qd_{k+1,j} - qd_{k,j}) / dt)^2), k = 0..T-2.
// rms(.) and .^95 (linear-interpolation percentile) are then taken over frames.
DynamicFeatures ComputeDynamicFeatures(const Clip& clip) {
  const int t = clip.num_frames;
  const int nj = clip.num_joints();
  if (t < 1) ThrowError("clip '{}': field num_frames: {} (need at least 1)", clip.name, t);
  if (!(clip.fps > 0.0)) ThrowError("clip '{}': field fps: {} (must be > 0)", clip.name, clip.fps);
  if (static_cast<int>(clip.root_lin_vel.size()) != 3 * t || static_cast<int>(clip.root_ang_vel.size()) != 3 * t ||
      static_cast<int>(clip.root_pos.size()) != 3 * t || static_cast<int>(clip.joint_vel.size()) != nj * t) {
    ThrowError("clip '{}': root_pos/root_lin_vel/root_ang_vel/joint_vel sizes {}/{}/{}/{} do not match {} frames x {} joints",
               clip.name, clip.root_pos.size(), clip.root_lin_vel.size(), clip.root_ang_vel.size(),
               clip.joint_vel.size(), t, nj);
  }
  const double fps = clip.fps;
  std::vector<double> v_xy(t), v_root(t), a_root, yaw_rate(t), qd(t), qdd;
  double z_min = clip.root_pos[2], z_max = clip.root_pos[2], vz_max = 0.0;
  for (int f = 0; f < t; ++f) {
    const double* v = &clip.root_lin_vel[3 * f];
    v_xy[f] = std::hypot(v[0], v[1]);
    v_root[f] = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    vz_max = std::max(vz_max, std::abs(v[2]));
    z_min = std::min(z_min, clip.root_pos[3 * f + 2]);
    z_max = std::max(z_max, clip.root_pos[3 * f + 2]);
    yaw_rate[f] = std::abs(clip.root_ang_vel[3 * f + 2]);
    double sq = 0.0;
    for (int j = 0; j < nj; ++j) sq += clip.joint_vel[f * nj + j] * clip.joint_vel[f * nj + j];
    qd[f] = nj > 0 ? std::sqrt(sq / nj) : 0.0;
  }
  for (int k = 0; k + 1 < t; ++k) {
    // a_k = |v_{k+1} - v_k| * fps
    const double* v0 = &clip.root_lin_vel[3 * k];
    const double* v1 = &clip.root_lin_vel[3 * (k + 1)];
    a_root.push_back(std::sqrt((v1[0] - v0[0]) * (v1[0] - v0[0]) + (v1[1] - v0[1]) * (v1[1] - v0[1]) +
                               (v1[2] - v0[2]) * (v1[2] - v0[2])) * fps);
    // qdd_k = RMS_j (qd_{k+1,j} - qd_{k,j}) * fps
    double sq = 0.0;
    for (int j = 0; j < nj; ++j) {
      const double d = (clip.joint_vel[(k + 1) * nj + j] - clip.joint_vel[k * nj + j]) * fps;
      sq += d * d;
    }
    qdd.push_back(nj > 0 ? std::sqrt(sq / nj) : 0.0);
  }

  DynamicFeatures phi{};
  phi[0] = std::accumulate(v_xy.begin(), v_xy.end(), 0.0) / t;  // mean v_xy
  phi[1] = *std::max_element(v_xy.begin(), v_xy.end());          // max v_xy
  phi[2] = P95(v_root);                                           // v_root^95
  phi[3] = P95(a_root);                                           // a_root^95
  phi[4] = z_max - z_min;                                         // dz
  phi[5] = vz_max;                                                // max |v_z|
  phi[6] = Rms(yaw_rate);                                         // rms(psi_dot)
  phi[7] = P95(yaw_rate);                                         // psi_dot^95
  phi[8] = Rms(qd);                                               // rms(qd)
  phi[9] = P95(qd);                                               // qd^95
  phi[10] = Rms(qdd);                                             // rms(qdd)
  phi[11] = P95(qdd);                                             // qdd^95
  return phi;
}

// Table (app_dynamic_weights), in phi order.
std::vector<double> PaperDynamicWeights() {
  return {0.08, 0.08, 0.10, 0.12, 0.10, 0.10, 0.08, 0.08, 0.10, 0.08, 0.10, 0.08};
}

// Rank r = p / 100 * (n - 1); value = x_(floor r) + (r - floor r) * (x_(floor r + 1) - x_(floor r)).
double Percentile(std::vector<double> values, double p) {
  if (values.empty()) ThrowError("Percentile: values: empty (need at least one value)");
  if (!(p >= 0.0 && p <= 100.0)) ThrowError("Percentile: p: {} (expected a value in [0, 100])", p);
  std::sort(values.begin(), values.end());
  const double rank = p / 100.0 * static_cast<double>(values.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(rank));
  const size_t hi = std::min(lo + 1, values.size() - 1);
  const double frac = rank - static_cast<double>(lo);
  return values[lo] + frac * (values[hi] - values[lo]);
}

std::vector<double> DynamicScores(const std::vector<DynamicFeatures>& pool, const config::DynamicSplitConfig& config) {
  std::vector<double> weights(config.weights().begin(), config.weights().end());
  if (weights.empty()) weights = PaperDynamicWeights();
  if (static_cast<int>(weights.size()) != kNumDynamicFeatures) {
    ThrowError("DynamicSplitConfig: field weights: has {} values (expected {} or none for the paper's)",
               weights.size(), kNumDynamicFeatures);
  }
  const double lo_p = config.low_percentile(), hi_p = config.high_percentile();
  if (!(lo_p >= 0.0 && lo_p < hi_p && hi_p <= 100.0)) {
    ThrowError("DynamicSplitConfig: fields low_percentile/high_percentile: {}/{} (expected 0 <= low < high <= 100)",
               lo_p, hi_p);
  }
  std::vector<double> scores(pool.size(), 0.0);
  if (pool.empty()) return scores;
  std::vector<double> column(pool.size());
  for (int k = 0; k < kNumDynamicFeatures; ++k) {
    for (size_t i = 0; i < pool.size(); ++i) column[i] = pool[i][k];
    const double p_lo = Percentile(column, lo_p), p_hi = Percentile(column, hi_p);
    const double span = p_hi - p_lo;
    for (size_t i = 0; i < pool.size(); ++i) {
      // phi~_ik = clip((phi_ik - P5_k) / (P95_k - P5_k), 0, 1); 0 when P95 == P5.
      const double normalized = span > 0.0 ? std::clamp((column[i] - p_lo) / span, 0.0, 1.0) : 0.0;
      scores[i] += weights[k] * normalized;  // d_i = sum_k w_k phi~_ik
    }
  }
  return scores;
}

std::vector<int> SelectDynamic(const std::vector<double>& scores, int top_k) {
  if (top_k < 0) ThrowError("SelectDynamic: top_k: {} (expected >= 0)", top_k);
  std::vector<int> order(scores.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return scores[a] > scores[b]; });
  if (static_cast<size_t>(top_k) < order.size()) order.resize(top_k);
  return order;
}

std::vector<int> SelectRandom(int pool_size, int count, uint64_t seed, const std::vector<int>& exclude) {
  if (pool_size < 0) ThrowError("SelectRandom: pool_size: {} (expected >= 0)", pool_size);
  if (count < 0) ThrowError("SelectRandom: count: {} (expected >= 0)", count);
  std::vector<char> excluded(pool_size, 0);
  for (int i : exclude) {
    if (i >= 0 && i < pool_size) excluded[i] = 1;
  }
  std::vector<int> candidates;
  for (int i = 0; i < pool_size; ++i) {
    if (!excluded[i]) candidates.push_back(i);
  }
  if (static_cast<size_t>(count) > candidates.size()) {
    ThrowError("SelectRandom: count: {} exceeds the {} available indices ({} in the pool, {} excluded)", count,
               candidates.size(), pool_size, pool_size - static_cast<int>(candidates.size()));
  }
  // Partial Fisher-Yates: position i takes a uniform pick of candidates[i..].
  Rng rng(seed, 0);
  for (int i = 0; i < count; ++i) {
    const size_t j = i + static_cast<size_t>(rng.UniformInt(candidates.size() - i));
    std::swap(candidates[i], candidates[j]);
  }
  candidates.resize(count);
  return candidates;
}

}  // namespace heft

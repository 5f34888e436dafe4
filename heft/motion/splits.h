// Evaluation splits (Appendix A): D_dynamic from the 12-feature dynamics
// vector phi with P5/P95 percentile normalization and the paper's weights,
// D_random as a seeded uniform sample, and held-out sets kept out of
// training.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "heft/motion.pb.h"
#include "heft/motion/clip.h"

namespace heft {

constexpr int kNumDynamicFeatures = 12;

// phi_i = {mean v_xy, max v_xy, v_root^95, a_root^95, dz, max v_z,
//          rms(yaw rate), yaw rate^95, rms(qd), qd^95, rms(qdd), qdd^95},
// computed over frames of the 50 Hz reference (per-frame definitions in
// splits.cc: joint terms use the RMS over joints at each frame;
// accelerations are forward differences of the velocities). Throws
// heft::Error if the clip has no frames, fps <= 0 or mis-sized arrays.
using DynamicFeatures = std::array<double, kNumDynamicFeatures>;
DynamicFeatures ComputeDynamicFeatures(const Clip& clip);

// The paper's weights: 0.08, 0.08, 0.10, 0.12, 0.10, 0.10, 0.08, 0.08,
// 0.10, 0.08, 0.10, 0.08.
std::vector<double> PaperDynamicWeights();

// Percentile (linear interpolation between order statistics), p in [0,100].
// Throws heft::Error if values is empty or p is outside [0, 100].
double Percentile(std::vector<double> values, double p);

// d_i = sum_k w_k clip((phi_ik - P5_k) / (P95_k - P5_k), 0, 1) over the pool;
// a feature with P95_k == P5_k contributes 0. Weights are config.weights, or
// the paper's when empty; percentiles are config.low/high_percentile.
// Throws heft::Error if weights has a count other than 12 or the
// percentiles are not 0 <= low < high <= 100.
std::vector<double> DynamicScores(const std::vector<DynamicFeatures>& pool, const config::DynamicSplitConfig& config);

// Indices of the top_k scores, descending (ties by index); all indices if
// top_k >= scores.size(). Throws heft::Error if top_k < 0.
std::vector<int> SelectDynamic(const std::vector<double>& scores, int top_k);

// `count` distinct indices of [0, pool_size) not in `exclude`, drawn
// uniformly without replacement from heft::Rng(seed, 0), in draw order.
// Out-of-range entries of exclude are ignored. Throws heft::Error if count
// exceeds the indices left or count or pool_size is negative.
std::vector<int> SelectRandom(int pool_size, int count, uint64_t seed, const std::vector<int>& exclude);

}  // namespace heft

// Evaluation splits (Appendix A): the dynamics features phi, P5/P95
// normalization and weighted score d_i on a hand-computed three-clip pool,
// percentiles, top-K ordering and the seeded uniform D_random sample.
#include "heft/motion/splits.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "heft/common/error.h"

namespace heft {
namespace {

// A clip with `frames` frames and two joints; only the arrays the features
// read are filled (root z, root linear/angular velocity, joint velocity).
Clip TinyClip(const std::vector<double>& root_z, const std::vector<std::array<double, 3>>& lin_vel,
              const std::vector<double>& yaw_rate, const std::vector<std::array<double, 2>>& joint_vel) {
  Clip clip;
  clip.name = "tiny";
  clip.fps = 50.0;
  clip.joint_names = {"a", "b"};
  clip.Allocate(static_cast<int>(root_z.size()));
  for (int f = 0; f < clip.num_frames; ++f) {
    clip.root_pos[3 * f + 2] = root_z[f];
    for (int i = 0; i < 3; ++i) clip.root_lin_vel[3 * f + i] = lin_vel[f][i];
    clip.root_ang_vel[3 * f + 2] = yaw_rate[f];
    for (int j = 0; j < 2; ++j) clip.joint_vel[2 * f + j] = joint_vel[f][j];
  }
  return clip;
}

// A: at rest. B: steady 1 m/s forward, rising 0.1 m, yawing at 0.5 rad/s,
// joints at 1 rad/s. C: accelerates from (0, 0, -2) to (3, 4, 0) m/s in one
// frame (dt = 0.02 s), rises 0.2 m, yaw rate -1 then 2 rad/s, joints from
// (3, 4) to (0, 0) rad/s.
Clip ClipA() { return TinyClip({0.8, 0.8}, {{0, 0, 0}, {0, 0, 0}}, {0, 0}, {{0, 0}, {0, 0}}); }
Clip ClipB() { return TinyClip({0.8, 0.9}, {{1, 0, 0}, {1, 0, 0}}, {0.5, 0.5}, {{1, 1}, {1, 1}}); }
Clip ClipC() { return TinyClip({0.8, 1.0}, {{0, 0, -2}, {3, 4, 0}}, {-1, 2}, {{3, 4}, {0, 0}}); }

TEST(Percentile, InterpolatesLinearlyBetweenOrderStatistics) {
  // Sorted {1, 2, 3}: rank r = p / 100 * 2.
  EXPECT_DOUBLE_EQ(Percentile({3, 1, 2}, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(Percentile({3, 1, 2}, 50.0), 2.0);
  EXPECT_DOUBLE_EQ(Percentile({3, 1, 2}, 100.0), 3.0);
  EXPECT_DOUBLE_EQ(Percentile({3, 1, 2}, 25.0), 1.5);
  EXPECT_DOUBLE_EQ(Percentile({3, 1, 2}, 5.0), 1.1);   // 1 + 0.1 (2 - 1)
  EXPECT_DOUBLE_EQ(Percentile({3, 1, 2}, 95.0), 2.9);  // 2 + 0.9 (3 - 2)
  EXPECT_DOUBLE_EQ(Percentile({7.0}, 95.0), 7.0);
  // Four values: r = 0.95 * 3 = 2.85 -> 30 + 0.85 (40 - 30).
  EXPECT_NEAR(Percentile({10, 40, 20, 30}, 95.0), 38.5, 1e-12);
}

TEST(Percentile, RejectsEmptyInputAndPercentilesOutsideZeroToHundred) {
  EXPECT_THROW(Percentile({}, 50.0), Error);
  EXPECT_THROW(Percentile({1.0}, -1.0), Error);
  EXPECT_THROW(Percentile({1.0}, 100.5), Error);
}

TEST(DynamicFeatures, AreHandComputedOnTinyClips) {
  const DynamicFeatures b = ComputeDynamicFeatures(ClipB());
  const std::array<double, 12> expected_b = {1, 1, 1, 0, 0.1, 0, 0.5, 0.5, 1, 1, 0, 0};
  for (int k = 0; k < kNumDynamicFeatures; ++k) EXPECT_NEAR(b[k], expected_b[k], 1e-12) << "feature " << k;

  const DynamicFeatures c = ComputeDynamicFeatures(ClipC());
  EXPECT_NEAR(c[0], 2.5, 1e-12);                          // mean |v_xy| of {0, 5}
  EXPECT_NEAR(c[1], 5.0, 1e-12);                          // max |v_xy|
  EXPECT_NEAR(c[2], 2.0 + 0.95 * 3.0, 1e-12);             // P95 of |v| = {2, 5}
  EXPECT_NEAR(c[3], std::sqrt(29.0) * 50.0, 1e-9);        // |(3, 4, 2)| / 0.02
  EXPECT_NEAR(c[4], 0.2, 1e-12);                          // dz
  EXPECT_NEAR(c[5], 2.0, 1e-12);                          // max |v_z|
  EXPECT_NEAR(c[6], std::sqrt((1.0 + 4.0) / 2.0), 1e-12); // rms of |yaw rate| {1, 2}
  EXPECT_NEAR(c[7], 1.0 + 0.95 * 1.0, 1e-12);             // P95 of {1, 2}
  // Per-frame qd = RMS over joints: {sqrt(12.5), 0}; rms over frames 2.5.
  EXPECT_NEAR(c[8], 2.5, 1e-12);
  EXPECT_NEAR(c[9], 0.95 * std::sqrt(12.5), 1e-12);
  // qdd = RMS_j of (-150, -200) rad/s^2: sqrt(31250), one difference.
  EXPECT_NEAR(c[10], std::sqrt(31250.0), 1e-9);
  EXPECT_NEAR(c[11], std::sqrt(31250.0), 1e-9);

  const DynamicFeatures a = ComputeDynamicFeatures(ClipA());
  for (int k = 0; k < kNumDynamicFeatures; ++k) EXPECT_EQ(a[k], 0.0) << "feature " << k;
}

TEST(DynamicFeatures, HandleASingleFrameClip) {
  const DynamicFeatures phi = ComputeDynamicFeatures(TinyClip({0.8}, {{0.3, 0.4, 0}}, {0.1}, {{0, 0}}));
  EXPECT_NEAR(phi[0], 0.5, 1e-12);
  EXPECT_EQ(phi[3], 0.0);   // no differences
  EXPECT_EQ(phi[10], 0.0);
}

TEST(DynamicScores, MatchAHandComputedThreeClipPool) {
  const std::vector<DynamicFeatures> pool = {ComputeDynamicFeatures(ClipA()), ComputeDynamicFeatures(ClipB()),
                                             ComputeDynamicFeatures(ClipC())};
  config::DynamicSplitConfig config;  // paper weights, P5 / P95
  const std::vector<double> d = DynamicScores(pool, config);
  ASSERT_EQ(d.size(), 3u);

  // For sorted a <= b <= c: P5 = a + 0.1 (b - a), P95 = b + 0.9 (c - b).
  auto normalized_middle = [](double a, double b, double c) {
    const double p5 = a + 0.1 * (b - a), p95 = b + 0.9 * (c - b);
    return std::clamp((b - p5) / (p95 - p5), 0.0, 1.0);
  };
  const std::vector<double> w = PaperDynamicWeights();
  // A is the minimum of every feature: below P5 -> 0 everywhere.
  EXPECT_NEAR(d[0], 0.0, 1e-12);
  // C is the maximum of every feature and above P95 -> 1 everywhere:
  // d_C = sum of the weights = 1.10.
  EXPECT_NEAR(d[2], 1.10, 1e-12);
  // B sits in the middle; features where B equals A (a_root, v_z, qdd) give 0.
  const double c3 = 2.0 + 0.95 * 3.0, c6 = std::sqrt(2.5), c7 = 1.95, c9 = 0.95 * std::sqrt(12.5);
  const double expected_b = w[0] * normalized_middle(0, 1, 2.5)       // (1 - 0.1) / (2.35 - 0.1) = 0.4
                            + w[1] * normalized_middle(0, 1, 5)       // 0.9 / 4.5 = 0.2
                            + w[2] * normalized_middle(0, 1, c3)      // 0.9 / 4.365
                            + w[4] * normalized_middle(0, 0.1, 0.2)   // 0.09 / 0.18 = 0.5
                            + w[6] * normalized_middle(0, 0.5, c6)    // 0.45 / 1.42302
                            + w[7] * normalized_middle(0, 0.5, c7)    // 0.45 / 1.755
                            + w[8] * normalized_middle(0, 1, 2.5)     // 0.4
                            + w[9] * normalized_middle(0, 1, c9);     // 0.9 / 3.02292
  EXPECT_NEAR(expected_b, 0.2282477, 1e-6);  // the same sum worked out by hand
  EXPECT_NEAR(d[1], expected_b, 1e-12);

  EXPECT_EQ(SelectDynamic(d, 2), (std::vector<int>{2, 1}));
}

TEST(DynamicScores, GiveZeroForFeaturesWhoseP95EqualsP5) {
  const DynamicFeatures same = ComputeDynamicFeatures(ClipB());
  const std::vector<double> d = DynamicScores({same, same, same}, config::DynamicSplitConfig());
  for (double v : d) EXPECT_EQ(v, 0.0);
}

TEST(DynamicScores, UseConfiguredWeightsAndRejectAWrongCount) {
  const std::vector<DynamicFeatures> pool = {ComputeDynamicFeatures(ClipA()), ComputeDynamicFeatures(ClipB()),
                                             ComputeDynamicFeatures(ClipC())};
  config::DynamicSplitConfig config;
  for (int k = 0; k < kNumDynamicFeatures; ++k) config.add_weights(k == 4 ? 1.0 : 0.0);
  const std::vector<double> d = DynamicScores(pool, config);
  EXPECT_NEAR(d[1], 0.5, 1e-12);  // only dz: (0.1 - 0.01) / (0.19 - 0.01)
  config.add_weights(1.0);
  EXPECT_THROW(DynamicScores(pool, config), Error);
}

TEST(SplitSelection, DynamicTakesTopKDescendingWithTiesByIndex) {
  const std::vector<double> scores = {0.2, 0.9, 0.5, 0.9, 0.1};
  EXPECT_EQ(SelectDynamic(scores, 3), (std::vector<int>{1, 3, 2}));
  EXPECT_EQ(SelectDynamic(scores, 10), (std::vector<int>{1, 3, 2, 0, 4}));
  EXPECT_TRUE(SelectDynamic(scores, 0).empty());
  EXPECT_THROW(SelectDynamic(scores, -1), Error);
}

TEST(SplitSelection, RandomIsSeededDistinctAndSkipsExcludedIndices) {
  const std::vector<int> exclude = {0, 5, 7, 99, 500};
  const std::vector<int> a = SelectRandom(100, 30, 42, exclude);
  EXPECT_EQ(a, SelectRandom(100, 30, 42, exclude));
  EXPECT_NE(a, SelectRandom(100, 30, 43, exclude));
  ASSERT_EQ(a.size(), 30u);
  const std::set<int> unique(a.begin(), a.end());
  EXPECT_EQ(unique.size(), 30u);
  for (int i : a) {
    EXPECT_GE(i, 0);
    EXPECT_LT(i, 100);
    EXPECT_EQ(std::count(exclude.begin(), exclude.end(), i), 0) << i;
  }
  // Everything that is left: 100 - 4 excluded in range.
  const std::vector<int> all = SelectRandom(100, 96, 1, exclude);
  EXPECT_EQ(std::set<int>(all.begin(), all.end()).size(), 96u);
}

TEST(SplitSelection, RandomIsUniformOverThePool) {
  // One pick from 10 over 20000 seeds: each index ~2000 (sd ~42).
  std::vector<int> counts(10, 0);
  for (uint64_t seed = 0; seed < 20000; ++seed) ++counts[SelectRandom(10, 1, seed, {})[0]];
  for (int c : counts) EXPECT_NEAR(c, 2000, 250);
}

TEST(SplitSelection, RandomFailsWhenTooFewIndicesRemain) {
  EXPECT_THROW(SelectRandom(10, 9, 1, {1, 2}), Error);
  EXPECT_THROW(SelectRandom(10, -1, 1, {}), Error);
  EXPECT_NO_THROW(SelectRandom(10, 8, 1, {1, 2}));
}

}  // namespace
}  // namespace heft

// Hand-computed checks of the PPO math: GAE, the clipped surrogate, L_adapt.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "heft/rl/gae.h"
#include "heft/rl/rma_learner.h"

namespace heft {
namespace {

constexpr double kGamma = 0.9, kLambda = 0.8;

TEST(Gae, ReturnsHandComputedWithoutDones) {
  // One env, T = 3, r = (1, 2, 3), V = (0.5, 1.0, 1.5), V_T = 2.
  const std::vector<float> r = {1, 2, 3}, v = {0.5f, 1.0f, 1.5f}, last = {2.0f};
  const std::vector<uint8_t> d = {0, 0, 0};
  std::vector<float> a(3), ret(3);
  ComputeGae(3, 1, r.data(), v.data(), d.data(), last.data(), kGamma, kLambda, a.data(), ret.data());
  // delta_2 = 3 + 0.9*2 - 1.5 = 3.3;   A_2 = 3.3
  // delta_1 = 2 + 0.9*1.5 - 1.0 = 2.35; A_1 = 2.35 + 0.72*3.3 = 4.726
  // delta_0 = 1 + 0.9*1.0 - 0.5 = 1.4;  A_0 = 1.4 + 0.72*4.726 = 4.80272
  EXPECT_NEAR(a[2], 3.3, 1e-5);
  EXPECT_NEAR(a[1], 4.726, 1e-5);
  EXPECT_NEAR(a[0], 4.80272, 1e-5);
  EXPECT_NEAR(ret[0], 4.80272 + 0.5, 1e-5);
}

TEST(Gae, TerminalStateCutsTheBootstrap) {
  // Termination at t = 1: A_1 = r_1 - V_1, and A_0 does not see t = 2.
  const std::vector<float> r = {1, 2, 3}, v = {0.5f, 1.0f, 1.5f}, last = {2.0f};
  const std::vector<uint8_t> d = {0, 1, 0};
  std::vector<float> a(3), ret(3);
  ComputeGae(3, 1, r.data(), v.data(), d.data(), last.data(), kGamma, kLambda, a.data(), ret.data());
  EXPECT_NEAR(a[2], 3.3, 1e-5);           // new episode, bootstraps from V_T
  EXPECT_NEAR(a[1], 2.0 - 1.0, 1e-5);     // delta_1 = r_1 - V_1, no future
  EXPECT_NEAR(a[0], 1.4 + 0.72 * 1.0, 1e-5);
}

TEST(Gae, TimeOutBootstrapsThroughTheReward) {
  // A time-out at t = 1 with V(s_final) = 4: the learner adds gamma * 4 to
  // r_1 and marks the step done, so A_1 = r_1 + 0.9*4 - V_1.
  const std::vector<float> r = {1, 2 + 0.9f * 4.0f, 3}, v = {0.5f, 1.0f, 1.5f}, last = {2.0f};
  const std::vector<uint8_t> d = {0, 1, 0};
  std::vector<float> a(3), ret(3);
  ComputeGae(3, 1, r.data(), v.data(), d.data(), last.data(), kGamma, kLambda, a.data(), ret.data());
  EXPECT_NEAR(a[1], 2 + 3.6 - 1.0, 1e-5);
  EXPECT_NEAR(ret[1], 2 + 3.6, 1e-5);
}

TEST(Gae, AdvantagesCarryAcrossRolloutBoundariesAndEnvsStayApart) {
  // Two envs, T = 2, time-major storage [t][n]. Env 1 is a copy of env 0
  // with a different V_T; the rollout's last value reaches every step.
  const std::vector<float> r = {1, 1, 1, 1}, v = {0, 0, 0, 0}, last = {10.0f, 0.0f};
  const std::vector<uint8_t> d = {0, 0, 0, 0};
  std::vector<float> a(4), ret(4);
  ComputeGae(2, 2, r.data(), v.data(), d.data(), last.data(), kGamma, kLambda, a.data(), ret.data());
  // env 0: A_1 = 1 + 9 = 10; A_0 = 1 + 0.72*10 = 8.2. env 1: A_1 = 1; A_0 = 1.72.
  EXPECT_NEAR(a[2], 10.0, 1e-5);
  EXPECT_NEAR(a[0], 8.2, 1e-5);
  EXPECT_NEAR(a[3], 1.0, 1e-5);
  EXPECT_NEAR(a[1], 1.72, 1e-5);
}

TEST(Ppo, ClippedSurrogateMatchesHandComputedValues) {
  // eps = 0.2. Sample 1: r = e^0.5 = 1.6487, A = +1 -> min(1.6487, 1.2) = 1.2.
  // Sample 2: r = e^-0.5 = 0.6065, A = +1 -> min(0.6065, 0.8) = 0.6065.
  // Sample 3: r = e^0.5, A = -1 -> min(-1.6487, -1.2) = -1.6487.
  // Sample 4: r = e^-0.5, A = -1 -> min(-0.6065, -0.8) = -0.8.
  const std::vector<float> lp = {0.5f, -0.5f, 0.5f, -0.5f}, old = {0, 0, 0, 0}, adv = {1, 1, -1, -1};
  const double expected = -(1.2 + std::exp(-0.5) - std::exp(0.5) - 0.8) / 4.0;
  EXPECT_NEAR(RmaLearner::ClippedSurrogate(lp, old, adv, 0.2), expected, 1e-6);
  // Inside the clip range the surrogate is -mean(r A).
  EXPECT_NEAR(RmaLearner::ClippedSurrogate({0.1f}, {0.0f}, {2.0f}, 0.2), -std::exp(0.1) * 2.0, 1e-6);
}

TEST(Rma, AdapterLossIsTheMeanSquaredLatentDistance) {
  // Two rows, latent 2: ||(1,2)-(0,0)||^2 = 5, ||(1,1)-(2,3)||^2 = 5 -> 5.
  EXPECT_NEAR(RmaLearner::AdapterLoss({1, 2, 1, 1}, {0, 0, 2, 3}, 2), 5.0, 1e-6);
  EXPECT_NEAR(RmaLearner::AdapterLoss({0.5f, 0.5f}, {0.5f, 0.5f}, 2), 0.0, 1e-9);
}

}  // namespace
}  // namespace heft

#include "heft/sim/payload.h"

#include <cmath>

#include <gtest/gtest.h>

#include "heft/common/error.h"

#include "tests/sim/sim_test_util.h"

namespace heft {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

config::PayloadConfig Instant() {
  config::PayloadConfig c;
  c.set_start_ramp_s(0.0);
  c.set_transition_s(0.0);
  return c;
}

double AngleFromDown(const Vec3& f) { return std::acos(-f.z() / f.norm()); }

TEST(PayloadModel, UpperBoundRampsWithProgressToFullScaleAtPointEight) {
  // Eq. window_load_sample: cap * clip(p / 0.8, 0, 1).
  EXPECT_DOUBLE_EQ(PayloadModel::LoadUpperBound(30, 0.0, 0.8), 0.0);
  EXPECT_DOUBLE_EQ(PayloadModel::LoadUpperBound(30, 0.4, 0.8), 15.0);
  EXPECT_DOUBLE_EQ(PayloadModel::LoadUpperBound(30, 0.8, 0.8), 30.0);
  EXPECT_DOUBLE_EQ(PayloadModel::LoadUpperBound(30, 1.0, 0.8), 30.0);
  EXPECT_DOUBLE_EQ(PayloadModel::LoadUpperBound(20, 0.2, 0.8), 5.0);
}

TEST(PayloadModel, EachWristCarriesItsShareOfTheLoadTimesGInsideTheCone) {
  PayloadModel model(Instant());
  WindowCaps caps(30.0);
  Rng rng(5, 0);
  for (int trial = 0; trial < 200; ++trial) {
    model.Reset(caps, "clip", 0.0, 1.0, rng);
    const double load = model.target_load_kg();
    const double s = model.left_fraction();
    ASSERT_GE(load, 0.0);
    ASSERT_LE(load, 30.0);
    EXPECT_NEAR(model.left_force().norm(), s * load * 9.81, 1e-9);
    EXPECT_NEAR(model.right_force().norm(), (1 - s) * load * 9.81, 1e-9);
    if (load * s > 1e-6) {
      EXPECT_LE(AngleFromDown(model.left_force()), 12.0 * kDeg + 1e-9);
    }
    if (load * (1 - s) > 1e-6) {
      EXPECT_LE(AngleFromDown(model.right_force()), 12.0 * kDeg + 1e-9);
    }
  }
}

TEST(PayloadModel, LoadsStayBelowTheProgressScaledCapWithAUniformMean) {
  PayloadModel model(Instant());
  WindowCaps caps(30.0);
  Rng rng(9, 0);
  double sum = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    model.Reset(caps, "clip", 0.0, 0.4, rng);  // bound 15 kg
    ASSERT_LE(model.target_load_kg(), 15.0);
    sum += model.target_load_kg();
  }
  EXPECT_NEAR(sum / n, 7.5, 0.3);
}

TEST(PayloadModel, LabeledCapsApplyPerWindowAndUnlabeledWindowsUseTheGlobalCap) {
  WindowCaps caps(30.0);
  caps.SetMotionCaps("walk", {0.0, 10.0});
  EXPECT_DOUBLE_EQ(caps.CapKg("walk", 0), 0.0);
  EXPECT_DOUBLE_EQ(caps.CapKg("walk", 1), 10.0);
  EXPECT_DOUBLE_EQ(caps.CapKg("walk", 2), 30.0);
  EXPECT_DOUBLE_EQ(caps.CapKg("other", 0), 30.0);
  EXPECT_THROW(caps.SetMotionCaps("bad", {-1.0}), Error);

  PayloadModel model(Instant());
  Rng rng(1, 0);
  model.Reset(caps, "walk", 1.0, 1.0, rng);  // window 0: cap 0
  EXPECT_EQ(model.window(), 0);
  EXPECT_DOUBLE_EQ(model.target_load_kg(), 0.0);
  model.Update(caps, "walk", 6.0, 5.0, 1.0, rng);  // window 1: cap 10
  EXPECT_EQ(model.window(), 1);
  EXPECT_DOUBLE_EQ(model.cap_kg(), 10.0);
  EXPECT_LE(model.target_load_kg(), 10.0);
}

TEST(PayloadModel, EpisodeCurriculumSamplesOneGlobalLoadPerEpisodeAndIgnoresWindowCaps) {
  // TWIST2+FC: F ~ U(0, global_cap * clip(p / 0.8, 0, 1)) once per episode.
  config::PayloadConfig c = Instant();
  c.set_curriculum(config::PayloadConfig::EPISODE);
  WindowCaps caps(30.0);
  caps.SetMotionCaps("walk", {0.0, 0.0, 0.0});
  PayloadModel model(c);
  Rng rng(3, 0);
  double sum = 0;
  const int n = 2000;
  for (int trial = 0; trial < n; ++trial) {
    model.Reset(caps, "walk", 1.0, 0.4, rng);  // bound 30 * 0.5 = 15 kg
    const double load = model.target_load_kg();
    ASSERT_LE(load, 15.0);
    EXPECT_DOUBLE_EQ(model.cap_kg(), 30.0);  // the window's label 0 is ignored
    sum += load;
    // Later windows keep the episode's load and forces.
    const Vec3 left = model.left_force();
    model.Update(caps, "walk", 6.0, 5.0, 0.4, rng);
    model.Update(caps, "walk", 11.0, 10.0, 0.4, rng);
    ASSERT_EQ(model.window(), 2);
    ASSERT_DOUBLE_EQ(model.target_load_kg(), load);
    ASSERT_TRUE(model.left_force().isApprox(left) || left.norm() < 1e-12);
  }
  EXPECT_NEAR(sum / n, 7.5, 0.4);
}

TEST(PayloadModel, ALoadOverrideFixesEveryWindowsLoadIncludingZero) {
  config::PayloadConfig c = Instant();
  c.set_split_min(0.5);
  c.set_split_max(0.5);
  c.set_cone_deg(0.0);
  PayloadModel model(c);
  WindowCaps caps(30.0);
  caps.SetMotionCaps("walk", {0.0, 10.0});
  Rng rng(4, 0);
  // Labeling: the candidate load, whatever the window's cap or progress.
  model.SetLoadOverrideKg(12.0);
  model.Reset(caps, "walk", 1.0, 0.0, rng);
  EXPECT_DOUBLE_EQ(model.target_load_kg(), 12.0);
  EXPECT_DOUBLE_EQ(model.clip_time_s(), 1.0);
  EXPECT_NEAR((model.left_force() - Vec3(0, 0, -6.0 * 9.81)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((model.right_force() - Vec3(0, 0, -6.0 * 9.81)).norm(), 0.0, 1e-12);
  model.Update(caps, "walk", 6.0, 5.0, 0.0, rng);
  EXPECT_EQ(model.window(), 1);
  EXPECT_DOUBLE_EQ(model.target_load_kg(), 12.0);
  EXPECT_DOUBLE_EQ(model.clip_time_s(), 6.0);
  // 0 means no load (a config's fixed_load_kg of 0 means "sample").
  model.SetLoadOverrideKg(0.0);
  model.Reset(caps, "other", 0.0, 1.0, rng);
  EXPECT_DOUBLE_EQ(model.target_load_kg(), 0.0);
  EXPECT_DOUBLE_EQ(model.applied_load_kg(), 0.0);
  // Negative: back to Eq. window_load_sample.
  model.SetLoadOverrideKg(-1.0);
  double sum = 0;
  for (int i = 0; i < 50; ++i) {
    model.Reset(caps, "other", 0.0, 1.0, rng);
    sum += model.target_load_kg();
  }
  EXPECT_GT(sum, 0.0);
}

TEST(PayloadModel, StartRampAndWindowTransitionsAreLinear) {
  config::PayloadConfig c;
  c.set_start_ramp_s(1.0);
  c.set_transition_s(0.5);
  PayloadModel model(c);
  WindowCaps caps(30.0);
  Rng rng(3, 0);
  model.Reset(caps, "m", 0.0, 1.0, rng);
  const Vec3 full = model.left_force();
  EXPECT_NEAR(full.norm(), 0.0, 1e-12);  // ramp starts at zero
  model.Update(caps, "m", 0.5, 0.5, 1.0, rng);
  const double target = model.left_fraction() * model.target_load_kg() * 9.81;
  EXPECT_NEAR(model.left_force().norm(), 0.5 * target, 1e-9);
  model.Update(caps, "m", 2.0, 2.0, 1.0, rng);
  EXPECT_NEAR(model.left_force().norm(), target, 1e-9);
  const Vec3 before = model.left_force();
  // Window 1 begins at clip time 5 s: blend over 0.5 s.
  model.Update(caps, "m", 5.0, 5.0, 1.0, rng);
  EXPECT_NEAR((model.left_force() - before).norm(), 0.0, 1e-9);
  model.Update(caps, "m", 5.25, 5.25, 1.0, rng);
  const Vec3 halfway = model.left_force();
  model.Update(caps, "m", 5.5, 5.5, 1.0, rng);
  const Vec3 after = model.left_force();
  EXPECT_NEAR(after.norm(), model.left_fraction() * model.target_load_kg() * 9.81, 1e-9);
  EXPECT_NEAR((halfway - 0.5 * (before + after)).norm(), 0.0, 1e-9);
}

TEST(PayloadModel, ConeSamplesAreUniformOnTheSphericalCap) {
  Rng rng(11, 0);
  const double cone = 12.0 * kDeg;
  double mean_cos = 0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const Vec3 d = PayloadModel::SampleConeDirection(cone, rng);
    ASSERT_NEAR(d.norm(), 1.0, 1e-12);
    ASSERT_LE(std::acos(-d.z()), cone + 1e-12);
    mean_cos += -d.z();
  }
  // Uniform on the cap: E[cos theta] = (1 + cos(cone)) / 2.
  EXPECT_NEAR(mean_cos / n, 0.5 * (1 + std::cos(cone)), 1e-3);
}

TEST(PayloadInEnv, WristForcesAreAppliedOnlyToTheWristRollBodies) {
  auto robot = testing::LoadRobot("g1");
  auto c = testing::QuietConfig(*robot);
  c.mutable_payload()->set_enabled(true);
  c.mutable_payload()->set_start_ramp_s(0.0);
  c.mutable_payload()->set_transition_s(0.0);
  c.set_initial_progress(1.0);
  VectorEnv env(c, robot, testing::StandAndSway(*robot));
  env.Reset();
  std::vector<float> a = testing::ActionsFor(*robot, robot->init_pos().data());
  env.Step(a.data());
  TrackingEnv& e = env.env(0);
  const PayloadModel& p = e.payload();
  const double* fl = e.applied_force(0);
  const double* fr = e.applied_force(1);
  EXPECT_NEAR(Vec3(fl[0], fl[1], fl[2]).norm(), p.left_fraction() * p.target_load_kg() * 9.81, 1e-9);
  EXPECT_NEAR(Vec3(fr[0], fr[1], fr[2]).norm(), (1 - p.left_fraction()) * p.target_load_kg() * 9.81, 1e-9);
  double other = 0;
  for (int b = 0; b < e.model()->nbody; ++b) {
    if (b == robot->payload_body_ids()[0] || b == robot->payload_body_ids()[1]) continue;
    for (int i = 0; i < 6; ++i) other += std::abs(e.data()->xfrc_applied[6 * b + i]);
  }
  EXPECT_EQ(other, 0.0);
  const auto& lp = env.layouts().privileged;
  EXPECT_NEAR(env.privileged_obs()[lp.Get("payload_load").offset], p.applied_load_kg() / 30.0, 1e-6);
}

TEST(PayloadInEnv, TheLoadAppearsOnlyInPrivilegedObservations) {
  // Same seed and state, no load (progress 0) vs full load (progress 1):
  // at the reset the actors' observations are identical, the privileged
  // ones differ.
  auto robot = testing::LoadRobot("g1");
  auto c = testing::QuietConfig(*robot);
  c.mutable_payload()->set_enabled(true);
  c.mutable_payload()->set_start_ramp_s(0.0);
  auto observe = [&](double progress) {
    c.set_initial_progress(progress);
    VectorEnv env(c, robot, testing::StandAndSway(*robot));
    env.Reset();
    const auto& l = env.layouts();
    return std::vector<std::vector<float>>{
        {env.student_obs(), env.student_obs() + l.student.dim()},
        {env.teacher_obs(), env.teacher_obs() + l.teacher.dim()},
        {env.privileged_obs(), env.privileged_obs() + l.privileged.dim()}};
  };
  const auto none = observe(0.0), full = observe(1.0);
  EXPECT_EQ(none[0], full[0]) << "student";
  EXPECT_EQ(none[1], full[1]) << "teacher";
  EXPECT_NE(none[2], full[2]) << "privileged";
}

}  // namespace
}  // namespace heft

// Hand-computed checks of the PPO math: GAE, the clipped surrogate, L_adapt.
#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "heft/rl/gae.h"
#include "heft/rl/rma_learner.h"
#include "tests/testing/test_paths.h"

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

namespace heft {
namespace {

LearnerDims TinyDims() {
  LearnerDims d;
  d.teacher_obs = 6;
  d.student_obs = 5;
  d.privileged_obs = 4;
  d.critic_obs = 8;
  d.actions = 2;
  return d;
}

config::NetworkConfig TinyNet() {
  config::NetworkConfig n;
  n.add_actor_hidden(16);
  n.add_critic_hidden(16);
  n.add_encoder_hidden(8);
  n.set_latent_dim(3);
  n.add_adapter_hidden(8);
  return n;
}

// A small fixed-schedule PPO for these learners.
config::PpoConfig TinyPpo(int epochs) {
  config::PpoConfig ppo;
  ppo.set_rollout_length(8);
  ppo.set_minibatches(2);
  ppo.set_epochs(epochs);
  ppo.set_schedule(config::PpoConfig::FIXED);
  return ppo;
}

// Fills a rollout with fixed pseudo-random observations.
void FillRollout(RmaLearner& learner, int envs, const LearnerDims& d, std::vector<std::vector<float>>* obs) {
  obs->assign(4, {});
  const int dims[4] = {d.teacher_obs, d.student_obs, d.privileged_obs, d.critic_obs};
  for (int g = 0; g < 4; ++g) {
    (*obs)[g].resize(static_cast<size_t>(envs) * dims[g]);
    for (size_t i = 0; i < (*obs)[g].size(); ++i) (*obs)[g][i] = static_cast<float>(std::sin(0.37 * i + g));
  }
  std::vector<float> actions(static_cast<size_t>(envs) * d.actions), rewards(envs, 1.0f);
  std::vector<uint8_t> flags(envs, 0);
  while (!learner.RolloutFull()) {
    learner.Act(ObsBatch{(*obs)[0].data(), (*obs)[1].data(), (*obs)[2].data(), (*obs)[3].data()}, actions.data());
    learner.Record(rewards.data(), flags.data(), flags.data(), nullptr);
  }
}

TEST(RmaPhases, AdapterPhaseTrainsOnlyTheAdapterAndStudentAndReducesLAdapt) {
  const LearnerDims d = TinyDims();
  const config::PpoConfig ppo = TinyPpo(4);
  RmaLearner learner(TinyNet(), ppo, d, 4, 1, 1);
  learner.SetPhase(config::TrainConfig::ADAPTER);
  const auto before = learner.ExportTensors();
  std::vector<std::vector<float>> obs;
  double first = 0, last = 0;
  for (int u = 0; u < 15; ++u) {
    FillRollout(learner, 4, d, &obs);
    const UpdateStats s = learner.Update(ObsBatch{obs[0].data(), obs[1].data(), obs[2].data(), obs[3].data()});
    if (u == 0) first = s.adapter_loss;
    last = s.adapter_loss;
  }
  EXPECT_LT(last, 0.5 * first) << "L_adapt should fall (first " << first << ", last " << last << ")";
  const auto after = learner.ExportTensors();
  for (const auto& [name, t] : before) {
    const bool trainable = name.rfind("adapter.", 0) == 0 || name.rfind("student_actor.", 0) == 0;
    const bool normalizer = name.find("_norm.") != std::string::npos;  // running statistics move during rollouts
    if (trainable) {
      if (name.find("weight") != std::string::npos) {
        EXPECT_NE(after.at(name).data, t.data) << name << " did not train";
      }
    } else if (!normalizer && name != "learning_rate") {
      EXPECT_EQ(after.at(name).data, t.data) << name << " changed in the ADAPTER phase";
    }
  }
}

// ppo.adapter_rollout picks who acts in the ADAPTER phase: the teacher
// (behaviour cloning) or the student on the adapter's latent (DAgger); the
// other policy's means differ, so the actions tell which one acted.
TEST(RmaPhases, AdapterRolloutPicksWhichPolicyActs) {
  const LearnerDims d = TinyDims();
  config::NetworkConfig net = TinyNet();
  net.add_init_noise_std(1e-6);
  const int envs = 4;
  std::vector<std::vector<float>> obs(4);
  const int dims[4] = {d.teacher_obs, d.student_obs, d.privileged_obs, d.critic_obs};
  for (int g = 0; g < 4; ++g) {
    obs[g].resize(static_cast<size_t>(envs) * dims[g]);
    for (size_t i = 0; i < obs[g].size(); ++i) obs[g][i] = static_cast<float>(std::cos(0.29 * i + g));
  }
  const ObsBatch batch{obs[0].data(), obs[1].data(), obs[2].data(), obs[3].data()};
  for (const auto rollout : {config::PpoConfig::TEACHER_ACTS, config::PpoConfig::STUDENT_ACTS}) {
    config::PpoConfig ppo = TinyPpo(1);
    ppo.set_adapter_rollout(rollout);
    RmaLearner learner(net, ppo, d, envs, 1, 1);
    learner.SetPhase(config::TrainConfig::ADAPTER);
    // Act (the embedded trainer) and Sample (rollout workers, the overlapped
    // trainer) act alike. Act first: it updates the normalizers the others use.
    std::vector<float> acted(static_cast<size_t>(envs) * d.actions), sampled(acted.size()), teacher(acted.size()),
        student(acted.size());
    learner.Act(batch, acted.data());
    learner.Sample(batch, envs, sampled.data(), nullptr, nullptr);
    learner.ActDeterministic(batch, /*student=*/false, teacher.data());
    learner.ActDeterministic(batch, /*student=*/true, student.data());
    for (const auto* out : {&acted, &sampled}) {
      double to_teacher = 0, to_student = 0, apart = 0;
      for (size_t i = 0; i < out->size(); ++i) {
        to_teacher = std::max(to_teacher, std::abs(double{(*out)[i]} - teacher[i]));
        to_student = std::max(to_student, std::abs(double{(*out)[i]} - student[i]));
        apart = std::max(apart, std::abs(double{teacher[i]} - student[i]));
      }
      ASSERT_GT(apart, 1e-4) << "the two actors must differ for this test to tell them apart";
      const std::string what = config::PpoConfig::AdapterRollout_Name(rollout) + (out == &acted ? " Act" : " Sample");
      const bool student_acts = rollout == config::PpoConfig::STUDENT_ACTS;
      EXPECT_LT(student_acts ? to_student : to_teacher, 1e-4) << what;
      EXPECT_GT(student_acts ? to_teacher : to_student, 1e-4) << what;
    }
  }
}

// A training checkpoint carries Adam's moments and step counts: a learner
// that imports it in the same phase goes on with them (its next update
// counts on from the stored steps); one from a checkpoint without them (an
// older heft's), or from another phase's, starts them from zero.
TEST(RmaPhases, AResumedLearnerGoesOnWithAdamsMomentsAndOthersStartThemFromZero) {
  const LearnerDims d = TinyDims();
  const config::PpoConfig ppo = TinyPpo(2);
  RmaLearner a(TinyNet(), ppo, d, 4, 1, 1);
  std::vector<std::vector<float>> obs;
  for (int u = 0; u < 3; ++u) {
    FillRollout(a, 4, d, &obs);
    a.Update(ObsBatch{obs[0].data(), obs[1].data(), obs[2].data(), obs[3].data()});
  }
  const auto saved = a.ExportTensors(/*with_optimizer_state=*/true);
  EXPECT_EQ(a.ExportTensors().count("optimizer.phase"), 0u) << "only on request";
  int slots = 0;
  for (const auto& [name, t] : saved) {
    if (name.rfind("optimizer.step.", 0) != 0) continue;
    ++slots;
    EXPECT_EQ(t.data, std::vector<float>{12.0f}) << name << ": 3 updates x 2 epochs x 2 minibatches";
    const std::string param = name.substr(std::string("optimizer.step.").size());
    ASSERT_EQ(saved.count(param), 1u) << param;
    EXPECT_EQ(saved.at("optimizer.exp_avg." + param).shape, saved.at(param).shape);
    EXPECT_NE(saved.at("optimizer.exp_avg_sq." + param).data, std::vector<float>(saved.at(param).data.size(), 0.0f));
  }
  // Teacher phase: actor (2 layers), encoder (2), critic (2), weight and bias each, and the log-std.
  EXPECT_EQ(slots, 13);

  auto resumed = [&](const std::map<std::string, HostTensor>& tensors, config::TrainConfig::Phase stored,
                     config::TrainConfig::Phase phase) {
    auto l = std::make_unique<RmaLearner>(TinyNet(), ppo, d, 4, 7, 1);
    l->SetPhase(stored);
    l->ImportTensors(tensors, "ckpt", /*with_optimizer_state=*/true);
    l->SetPhase(phase);  // as the trainer does
    return l;
  };
  auto b = resumed(saved, config::TrainConfig::TEACHER, config::TrainConfig::TEACHER);
  EXPECT_TRUE(b->optimizer_state_restored());
  // An acting copy (a worker's, an evaluation's) leaves the state alone.
  RmaLearner acting(TinyNet(), ppo, d, 4, 7, 1);
  acting.ImportTensors(saved, "ckpt");
  EXPECT_FALSE(acting.optimizer_state_restored());
  EXPECT_EQ(acting.ExportTensors(true).at("optimizer.step.teacher_log_std").data, std::vector<float>{0.0f});
  // Another phase's state is not this phase's: not restored.
  RmaLearner other_phase(TinyNet(), ppo, d, 4, 7, 1);
  other_phase.SetPhase(config::TrainConfig::ADAPTER);
  other_phase.ImportTensors(saved, "ckpt", /*with_optimizer_state=*/true);
  EXPECT_FALSE(other_phase.optimizer_state_restored());
  const auto restored = b->ExportTensors(true);
  for (const auto& [name, t] : saved) EXPECT_EQ(restored.at(name).data, t.data) << name;
  FillRollout(*b, 4, d, &obs);
  b->Update(ObsBatch{obs[0].data(), obs[1].data(), obs[2].data(), obs[3].data()});
  EXPECT_EQ(b->ExportTensors(true).at("optimizer.step.teacher_log_std").data, std::vector<float>{16.0f});

  // Without the state (an older checkpoint): from zero.
  auto old_format = saved;
  for (auto it = old_format.begin(); it != old_format.end();) {
    it = it->first.rfind("optimizer.", 0) == 0 ? old_format.erase(it) : std::next(it);
  }
  auto c = resumed(old_format, config::TrainConfig::TEACHER, config::TrainConfig::TEACHER);
  EXPECT_FALSE(c->optimizer_state_restored());
  EXPECT_EQ(c->ExportTensors(true).at("optimizer.step.teacher_log_std").data, std::vector<float>{0.0f});
  // The next phase starts its own optimizer.
  auto e = resumed(saved, config::TrainConfig::TEACHER, config::TrainConfig::ADAPTER);
  EXPECT_EQ(e->ExportTensors(true).at("optimizer.phase").data, std::vector<float>{1.0f});
  EXPECT_EQ(e->ExportTensors(true).count("optimizer.step.teacher_log_std"), 0u);
  EXPECT_EQ(e->ExportTensors(true).at("optimizer.step.adapter.0.weight").data, std::vector<float>{0.0f});
  // A broken state names the file and the parameter.
  auto broken = saved;
  broken.erase("optimizer.exp_avg_sq.critic.0.weight");
  const std::string error = testing::ErrorOf([&] { resumed(broken, config::TrainConfig::TEACHER, config::TrainConfig::TEACHER); });
  EXPECT_NE(error.find("ckpt: checkpoint has optimizer state for phase TEACHER but none (or a broken one) for "
                       "parameter 'critic.0.weight'"),
            std::string::npos)
      << error;
}

TEST(RmaPhases, TimeOutsBootstrapThroughTheRewardAndTerminationsDoNot) {
  const LearnerDims d = TinyDims();
  config::PpoConfig ppo;
  ppo.set_rollout_length(2);
  ppo.set_reward_scale(1.0);
  RmaLearner learner(TinyNet(), ppo, d, 3, 1, 1);
  std::vector<std::vector<float>> obs(4);
  const int dims[4] = {d.teacher_obs, d.student_obs, d.privileged_obs, d.critic_obs};
  for (int g = 0; g < 4; ++g) obs[g].assign(static_cast<size_t>(3) * dims[g], 0.5f);
  std::vector<float> actions(6), rewards = {1.0f, 1.0f, 1.0f};
  // Env 0 continues, env 1 times out, env 2 terminates (and is also
  // flagged truncated: a termination wins).
  const std::vector<uint8_t> terminated = {0, 0, 1}, truncated = {0, 1, 1};
  learner.Act(ObsBatch{obs[0].data(), obs[1].data(), obs[2].data(), obs[3].data()}, actions.data());
  learner.Record(rewards.data(), terminated.data(), truncated.data(), obs[3].data());
  const auto r = learner.RecordedRewardsForTesting();
  EXPECT_EQ(r[0], 1.0f);
  EXPECT_NE(r[1], 1.0f);  // 1 + gamma * V(s_final)
  EXPECT_EQ(r[2], 1.0f);
  learner.ResetLearningRate();
  EXPECT_DOUBLE_EQ(learner.learning_rate(), ppo.learning_rate());
}

}  // namespace
}  // namespace heft

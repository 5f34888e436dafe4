// The distributed-mode learner API: a worker's Sample() and the learner's
// AddSegment() / UpdateFromSegments() agree on normalization and
// log-probabilities, merge observation statistics after the update, and
// bootstrap time-outs like Record().
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/rollout_buffer.h"

namespace heft {
namespace {

constexpr int kT = 4, kEnvs = 3, kTeacher = 7, kPriv = 5, kStudent = 6, kCritic = 9, kActions = 2;

struct Data {
  std::vector<float> teacher, privileged, student, critic, actions, log_prob, values, rewards, last_critic;
  std::vector<uint8_t> terminated, truncated;
  std::vector<int32_t> final_index;
  std::vector<float> final_critic;
};

LearnerDims Dims() {
  LearnerDims d;
  d.teacher_obs = kTeacher;
  d.privileged_obs = kPriv;
  d.student_obs = kStudent;
  d.critic_obs = kCritic;
  d.actions = kActions;
  return d;
}

config::PpoConfig Ppo(int epochs, int minibatches) {
  config::PpoConfig p;
  p.set_rollout_length(kT);
  p.set_epochs(epochs);
  p.set_minibatches(minibatches);
  return p;
}

std::vector<float> Random(std::mt19937& rng, size_t n, float offset, float scale) {
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> v(n);
  for (auto& x : v) x = offset + scale * g(rng);
  return v;
}

// A worker's T x envs rollout with `worker` acting (observations random).
Data Rollout(RmaLearner& worker, std::mt19937& rng, int envs) {
  Data d;
  const size_t rows = static_cast<size_t>(kT) * envs;
  d.teacher = Random(rng, rows * kTeacher, 3.0f, 2.0f);
  d.privileged = Random(rng, rows * kPriv, -1.0f, 0.5f);
  d.student = Random(rng, rows * kStudent, 0.5f, 4.0f);
  d.critic = Random(rng, rows * kCritic, 2.0f, 3.0f);
  d.actions.resize(rows * kActions);
  d.log_prob.resize(rows);
  d.values.resize(rows);
  for (int t = 0; t < kT; ++t) {
    const size_t r0 = static_cast<size_t>(t) * envs;
    const ObsBatch obs{&d.teacher[r0 * kTeacher], &d.student[r0 * kStudent], &d.privileged[r0 * kPriv],
                       &d.critic[r0 * kCritic]};
    worker.Sample(obs, envs, &d.actions[r0 * kActions], &d.log_prob[r0], &d.values[r0]);
  }
  d.rewards = Random(rng, rows, 1.0f, 0.3f);
  d.terminated.assign(rows, 0);
  d.truncated.assign(rows, 0);
  d.last_critic = Random(rng, static_cast<size_t>(envs) * kCritic, 2.0f, 3.0f);
  return d;
}

RolloutSegment SegmentOf(const Data& d, int envs) {
  RolloutSegment s;
  s.steps = kT;
  s.envs = envs;
  s.teacher = d.teacher.data();
  s.student = d.student.data();
  s.privileged = d.privileged.data();
  s.critic = d.critic.data();
  s.actions = d.actions.data();
  s.log_prob = d.log_prob.data();
  s.rewards = d.rewards.data();
  s.terminated = d.terminated.data();
  s.truncated = d.truncated.data();
  s.final_index = d.final_index.data();
  s.num_final = static_cast<int>(d.final_index.size());
  s.final_critic = d.final_critic.data();
  s.last_critic = d.last_critic.data();
  return s;
}

// The policy heads start at 0.01 gain (mean ~ 0 whatever the input); scale
// the teacher's output layer up so the mean depends on the normalized input.
void SharpenTeacher(RmaLearner& learner) {
  auto tensors = learner.ExportTensors();
  std::string last;
  int last_index = -1;
  for (const auto& [name, t] : tensors) {
    if (name.rfind("teacher_actor.", 0) != 0) continue;
    const int index = std::stoi(name.substr(14));
    if (index > last_index) last_index = index, last = name.substr(0, name.find('.', 14));
  }
  for (float& w : tensors.at(last + ".weight").data) w *= 100.0f;
  learner.ImportTensors(tensors, "sharpened");
}

TEST(Segments, WorkerAndLearnerAgreeSoTheFirstMinibatchIsOnPolicy) {
  const config::NetworkConfig net;
  // Learner: 2 chunks of 3 envs; worker holds the learner's exported state.
  RmaLearner learner(net, Ppo(1, 1), Dims(), 2 * kEnvs, 7, 1);
  SharpenTeacher(learner);
  RmaLearner worker(net, Ppo(1, 1), Dims(), kEnvs, 99, 1);
  worker.ImportTensors(learner.ExportTensors(), "learner");
  std::mt19937 rng(3);
  const Data a = Rollout(worker, rng, kEnvs), b = Rollout(worker, rng, kEnvs);
  learner.AddSegment(0, SegmentOf(a, kEnvs));
  EXPECT_EQ(learner.segment_columns(), kEnvs);
  learner.AddSegment(kEnvs, SegmentOf(b, kEnvs));
  const UpdateStats stats = learner.UpdateFromSegments();
  // One epoch, one minibatch: the KL and clip fraction are measured before
  // the optimizer step, so identical normalization and log-probs give 0.
  EXPECT_NEAR(stats.kl, 0.0, 1e-6);
  EXPECT_EQ(stats.clip_fraction, 0.0);
  EXPECT_EQ(stats.samples, 2 * kT * kEnvs);
  EXPECT_EQ(learner.segment_columns(), 0);
}

// One update of a learner (with `ppo`) on a segment from a worker that
// started from the learner's parameters and then shifted its normalizers
// with an embedded-mode step (a stale version).
UpdateStats UpdateOnAStaleWorkersSegment(const config::PpoConfig& ppo) {
  const config::NetworkConfig net;
  RmaLearner learner(net, ppo, Dims(), kEnvs, 7, 1);
  SharpenTeacher(learner);
  RmaLearner stale(net, Ppo(1, 1), Dims(), kEnvs, 7, 1);
  stale.ImportTensors(learner.ExportTensors(), "learner");
  std::mt19937 rng(4);
  {
    const Data warm = Rollout(stale, rng, kEnvs);
    std::vector<float> actions(kEnvs * kActions);
    const ObsBatch obs{warm.teacher.data(), warm.student.data(), warm.privileged.data(), warm.critic.data()};
    stale.Act(obs, actions.data());
  }
  const Data a = Rollout(stale, rng, kEnvs);
  learner.AddSegment(0, SegmentOf(a, kEnvs));
  return learner.UpdateFromSegments();
}

TEST(Segments, ANormalizerMismatchShowsAsOffPolicy) {
  // Control for the test above: a worker acting with other statistics
  // (a stale version) makes the first minibatch's ratio differ from 1.
  const UpdateStats stats = UpdateOnAStaleWorkersSegment(Ppo(1, 1));
  // The ratio (behaviour log-probs vs the learner's view of the same
  // actions) is off; the KL of the schedule compares pre- and post-step
  // means of the learner itself, so it stays ~0 either way.
  EXPECT_GT(stats.clip_fraction, 0.05);
}

TEST(Segments, DecoupledOffPolicyCentresTheRatioOnTheLearner) {
  // The stale worker of the test above, with decoupled_off_policy: the ratio
  // is taken against the learner's own pre-update policy, so the first
  // minibatch is on-policy again (no clipping), and the lag goes into the
  // advantage weights instead; an invalid weight cap is refused.
  config::PpoConfig ppo = Ppo(1, 1);
  ppo.set_decoupled_off_policy(true);
  const UpdateStats stats = UpdateOnAStaleWorkersSegment(ppo);
  EXPECT_EQ(stats.clip_fraction, 0.0);
  EXPECT_NEAR(stats.kl, 0.0, 1e-6);

  config::PpoConfig bad = Ppo(1, 1);
  bad.set_max_off_policy_weight(0.5);
  try {
    RmaLearner rejected(config::NetworkConfig(), bad, Dims(), kEnvs, 7, 1);
    ADD_FAILURE() << "max_off_policy_weight 0.5 was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("max_off_policy_weight 0.5"), std::string::npos) << e.what();
  }
}

TEST(Segments, DecoupledWeightsAreTheProximalOverTheBehaviourProbabilityCapped) {
  // A worker identical to the learner (behaviour = proximal), with two
  // samples' behaviour log-probabilities lowered by log 1.5 and log 3: their
  // weights are 1.5 and the cap 2; every other sample weighs 1.
  const config::NetworkConfig net;
  config::PpoConfig ppo = Ppo(1, 1);
  ppo.set_decoupled_off_policy(true);
  ppo.set_max_off_policy_weight(2.0);
  RmaLearner learner(net, ppo, Dims(), kEnvs, 7, 1);
  SharpenTeacher(learner);
  RmaLearner worker(net, Ppo(1, 1), Dims(), kEnvs, 99, 1);
  worker.ImportTensors(learner.ExportTensors(), "learner");
  std::mt19937 rng(5);
  Data a = Rollout(worker, rng, kEnvs);
  a.log_prob[1] -= std::log(1.5f);
  a.log_prob[4] -= std::log(3.0f);
  learner.AddSegment(0, SegmentOf(a, kEnvs));
  learner.UpdateFromSegments();
  const std::vector<float> w = learner.OffPolicyWeightsForTesting();
  ASSERT_EQ(w.size(), static_cast<size_t>(kT * kEnvs));
  for (size_t i = 0; i < w.size(); ++i) {
    const float want = i == 1 ? 1.5f : i == 4 ? 2.0f : 1.0f;
    EXPECT_NEAR(w[i], want, 1e-4) << "sample " << i;
  }
}

TEST(Segments, StatisticsMergeAfterTheUpdate) {
  const config::NetworkConfig net;
  RmaLearner learner(net, Ppo(1, 1), Dims(), kEnvs, 7, 1);
  std::mt19937 rng(5);
  const auto before = learner.ExportTensors().at("teacher_norm.mean").data;
  const Data a = Rollout(learner, rng, kEnvs);
  learner.AddSegment(0, SegmentOf(a, kEnvs));
  // Not merged yet: every chunk of the batch is normalized alike.
  EXPECT_EQ(learner.ExportTensors().at("teacher_norm.mean").data, before);
  learner.UpdateFromSegments();
  const auto after = learner.ExportTensors().at("teacher_norm.mean").data;
  const int rows = kT * kEnvs;
  for (int j = 0; j < kTeacher; ++j) {
    double mean = 0;
    for (int r = 0; r < rows; ++r) mean += a.teacher[r * kTeacher + j];
    mean /= rows;
    // Prior count 1e-4 at mean 0: the merged mean is the batch mean.
    EXPECT_NEAR(after[j], mean, 1e-4 * std::abs(mean) + 1e-5) << j;
  }
}

TEST(Segments, StudentStatisticsAloneFeedTheStudentNormalizerInTheTeacherPhase) {
  const config::NetworkConfig net;
  RmaLearner with_rows(net, Ppo(1, 1), Dims(), kEnvs, 7, 1), with_sums(net, Ppo(1, 1), Dims(), kEnvs, 7, 1);
  std::mt19937 rng(9);
  const Data a = Rollout(with_rows, rng, kEnvs);
  std::vector<double> sum(kStudent, 0.0), sum_sq(kStudent, 0.0);
  for (int r = 0; r < kT * kEnvs; ++r) {
    for (int j = 0; j < kStudent; ++j) {
      sum[j] += a.student[r * kStudent + j];
      sum_sq[j] += static_cast<double>(a.student[r * kStudent + j]) * a.student[r * kStudent + j];
    }
  }
  with_rows.AddSegment(0, SegmentOf(a, kEnvs));
  RolloutSegment stats_only = SegmentOf(a, kEnvs);
  stats_only.student = nullptr;
  stats_only.student_sum = sum.data();
  stats_only.student_sum_sq = sum_sq.data();
  with_sums.AddSegment(0, stats_only);
  with_rows.UpdateFromSegments();
  with_sums.UpdateFromSegments();
  for (const char* name : {"student_norm.mean", "student_norm.var"}) {
    const auto x = with_rows.ExportTensors().at(name).data, y = with_sums.ExportTensors().at(name).data;
    for (int j = 0; j < kStudent; ++j) EXPECT_NEAR(x[j], y[j], 1e-4 * (1 + std::abs(x[j]))) << name << " " << j;
  }
  // The student phase trains on student rows: statistics alone are refused.
  with_sums.SetPhase(config::TrainConfig::STUDENT);
  EXPECT_THROW(with_sums.AddSegment(0, stats_only), Error);
}

// The embedded trainer's teacher phase stores no student rows, but its
// Act still gathers their statistics for the adapter phase: after a rollout
// the student normalizer holds the rows' mean (from its zero prior).
TEST(EmbeddedTeacher, ActGathersStudentStatisticsWithoutStoringRows) {
  const config::NetworkConfig net;
  RmaLearner learner(net, Ppo(1, 1), Dims(), kEnvs, 7, 1);
  std::mt19937 rng(3);
  std::vector<double> sum(kStudent, 0.0);
  std::vector<float> actions(kEnvs * kActions);
  for (int t = 0; t < kT; ++t) {
    const auto teacher = Random(rng, kEnvs * kTeacher, 0.0f, 1.0f), priv = Random(rng, kEnvs * kPriv, 0.0f, 1.0f),
               student = Random(rng, kEnvs * kStudent, 5.0f, 2.0f), critic = Random(rng, kEnvs * kCritic, 0.0f, 1.0f);
    for (int r = 0; r < kEnvs; ++r) {
      for (int j = 0; j < kStudent; ++j) sum[j] += student[r * kStudent + j];
    }
    learner.Act(ObsBatch{teacher.data(), student.data(), priv.data(), critic.data()}, actions.data());
    const std::vector<float> rewards(kEnvs, 1.0f);
    const std::vector<uint8_t> flags(kEnvs, 0);
    learner.Record(rewards.data(), flags.data(), flags.data(), nullptr);
  }
  const auto mean = learner.ExportTensors().at("student_norm.mean").data;
  for (int j = 0; j < kStudent; ++j) EXPECT_NEAR(mean[j], sum[j] / (kT * kEnvs), 1e-3) << j;
  const std::vector<float> last_critic(kEnvs * kCritic, 0.0f);
  EXPECT_NO_THROW(learner.Update(ObsBatch{nullptr, nullptr, nullptr, last_critic.data()}));
}

// Building another learner (an evaluation's, with its own seed) never moves
// a training learner's random stream: its sampled actions are the same
// whether or not one was built in between.
TEST(EmbeddedTeacher, BuildingAnotherLearnerLeavesThisOnesRandomStreamAlone) {
  const config::NetworkConfig net;
  std::mt19937 rng(4);
  const auto teacher = Random(rng, kEnvs * kTeacher, 0.0f, 1.0f), priv = Random(rng, kEnvs * kPriv, 0.0f, 1.0f),
             student = Random(rng, kEnvs * kStudent, 0.0f, 1.0f), critic = Random(rng, kEnvs * kCritic, 0.0f, 1.0f);
  const ObsBatch obs{teacher.data(), student.data(), priv.data(), critic.data()};
  auto sample_twice = [&](bool build_another) {
    RmaLearner learner(net, Ppo(1, 1), Dims(), kEnvs, 11, 1);
    std::vector<float> a(kEnvs * kActions), b(kEnvs * kActions);
    learner.Sample(obs, kEnvs, a.data(), nullptr, nullptr);
    if (build_another) RmaLearner other(net, Ppo(1, 1), Dims(), kEnvs, 1, 1);
    learner.Sample(obs, kEnvs, b.data(), nullptr, nullptr);
    a.insert(a.end(), b.begin(), b.end());
    return a;
  };
  EXPECT_EQ(sample_twice(false), sample_twice(true));
}

TEST(Segments, TimeOutsBootstrapWithTheCriticAndTerminationsDoNot) {
  const config::NetworkConfig net;
  RmaLearner learner(net, Ppo(1, 1), Dims(), kEnvs, 7, 1);
  RmaLearner worker(net, Ppo(1, 1), Dims(), kEnvs, 8, 1);
  worker.ImportTensors(learner.ExportTensors(), "learner");
  std::mt19937 rng(6);
  Data a = Rollout(worker, rng, kEnvs);
  // Row (t=1, env 2) times out; row (t=2, env 0) terminates.
  const int timeout_row = 1 * kEnvs + 2, terminal_row = 2 * kEnvs + 0;
  a.truncated[timeout_row] = 1;
  a.terminated[terminal_row] = 1;
  a.final_index = {timeout_row};
  a.final_critic = Random(rng, kCritic, 2.0f, 3.0f);
  // V(s_final) as the worker (same parameters) computes it.
  std::vector<float> v_final(1);
  {
    std::vector<float> dummy_t(kTeacher), dummy_s(kStudent), dummy_p(kPriv);
    const ObsBatch obs{dummy_t.data(), dummy_s.data(), dummy_p.data(), a.final_critic.data()};
    worker.Sample(obs, 1, nullptr, nullptr, v_final.data());
  }
  learner.AddSegment(0, SegmentOf(a, kEnvs));
  const auto recorded = learner.RecordedRewardsForTesting();
  const double scale = config::PpoConfig().reward_scale(), gamma = config::PpoConfig().gamma();
  EXPECT_NEAR(recorded[timeout_row], a.rewards[timeout_row] * scale + gamma * v_final[0], 1e-5);
  EXPECT_NEAR(recorded[terminal_row], a.rewards[terminal_row] * scale, 1e-6);
  EXPECT_NEAR(recorded[0], a.rewards[0] * scale, 1e-6);
}

TEST(Segments, BadShapesThrow) {
  const config::NetworkConfig net;
  RmaLearner learner(net, Ppo(1, 1), Dims(), kEnvs, 7, 1);
  std::mt19937 rng(7);
  const Data a = Rollout(learner, rng, kEnvs);
  RolloutSegment s = SegmentOf(a, kEnvs);
  s.steps = kT + 1;
  EXPECT_THROW(learner.AddSegment(0, s), Error);
  s = SegmentOf(a, kEnvs);
  EXPECT_THROW(learner.AddSegment(1, s), Error);  // 3 envs from column 1 overflow 3 columns
  s.critic = nullptr;
  EXPECT_THROW(learner.AddSegment(0, s), Error);
  EXPECT_THROW(learner.UpdateFromSegments(), Error);  // no columns filled
}

// The embedded trainer's RolloutBuffer gives AddSegment what a hand-made
// segment gives: the same rows, time-outs (a row both terminated and
// truncated is a termination, not a time-out) and, in the TEACHER phase,
// the student columns' sums instead of rows.
TEST(RolloutBuffer, FillsTheSegmentAddSegmentTakes) {
  const config::NetworkConfig net;
  RmaLearner worker(net, Ppo(1, 1), Dims(), kEnvs, 8, 1);
  std::mt19937 rng(9);
  Data a = Rollout(worker, rng, kEnvs);
  const int timeout_row = 1 * kEnvs + 2, both_row = 2 * kEnvs + 1;
  a.truncated[timeout_row] = 1;
  a.truncated[both_row] = 1;
  a.terminated[both_row] = 1;
  a.final_index = {timeout_row};
  a.final_critic = Random(rng, kCritic, 2.0f, 3.0f);
  std::vector<float> final_rows(static_cast<size_t>(kEnvs) * kCritic, -99.0f);
  std::copy(a.final_critic.begin(), a.final_critic.end(), final_rows.begin() + 2 * kCritic);

  for (const bool stats_only : {false, true}) {
    RolloutBuffer buffer(Dims(), kT, kEnvs);
    buffer.Begin(stats_only);
    for (int t = 0; t < kT; ++t) {
      const size_t r0 = static_cast<size_t>(t) * kEnvs;
      buffer.RecordInputs(t, ObsBatch{&a.teacher[r0 * kTeacher], &a.student[r0 * kStudent],
                                      &a.privileged[r0 * kPriv], &a.critic[r0 * kCritic]});
      std::copy_n(&a.actions[r0 * kActions], kEnvs * kActions, buffer.actions(t));
      std::copy_n(&a.log_prob[r0], kEnvs, buffer.log_prob(t));
      const std::vector<float> no_final(static_cast<size_t>(kEnvs) * kCritic, -99.0f);
      buffer.RecordResults(t, &a.rewards[r0], &a.terminated[r0], &a.truncated[r0],
                           t == 1 ? final_rows.data() : no_final.data());
    }
    buffer.RecordLast(a.last_critic.data());
    const RolloutSegment seg = buffer.segment();
    ASSERT_EQ(seg.num_final, 1);
    EXPECT_EQ(seg.final_index[0], timeout_row);
    EXPECT_EQ(std::vector<float>(seg.final_critic, seg.final_critic + kCritic), a.final_critic);
    EXPECT_EQ(seg.student == nullptr, stats_only);
    if (stats_only) {
      ASSERT_NE(seg.student_sum, nullptr);
      double sum0 = 0;
      for (int r = 0; r < kT * kEnvs; ++r) sum0 += a.student[static_cast<size_t>(r) * kStudent];
      EXPECT_NEAR(seg.student_sum[0], sum0, 1e-9);
    }
    // Two learners from one seed, one fed the buffer, one the hand-made
    // segment: the same recorded rewards and the same update.
    RmaLearner from_buffer(net, Ppo(1, 1), Dims(), kEnvs, 7, 1), by_hand(net, Ppo(1, 1), Dims(), kEnvs, 7, 1);
    from_buffer.AddSegment(0, seg);
    RolloutSegment hand = SegmentOf(a, kEnvs);
    if (stats_only) {
      hand.student = nullptr;
      hand.student_sum = seg.student_sum;
      hand.student_sum_sq = seg.student_sum_sq;
    }
    by_hand.AddSegment(0, hand);
    EXPECT_EQ(from_buffer.RecordedRewardsForTesting(), by_hand.RecordedRewardsForTesting());
    const UpdateStats x = from_buffer.UpdateFromSegments(), y = by_hand.UpdateFromSegments();
    EXPECT_EQ(x.surrogate_loss, y.surrogate_loss);
    EXPECT_EQ(x.value_loss, y.value_loss);
    const auto tx = from_buffer.ExportTensors(), ty = by_hand.ExportTensors();
    for (const auto& [name, t] : tx) EXPECT_EQ(t.data, ty.at(name).data) << name;
  }
}

}  // namespace
}  // namespace heft

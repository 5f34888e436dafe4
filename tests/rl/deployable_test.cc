#include "heft/rl/deployable_policy.h"

#include <cmath>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/rng.h"
#include "heft/rl/rma_learner.h"
#include "tests/rl/small_learner.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

TEST(DeployablePolicy, MatchesTheTrainingForwardPassWithinOneInHundredThousand) {
  testing::SmallLearner small = testing::MakeSmallLearner();
  RmaLearner& learner = *small.learner;
  const config::NetworkConfig& net = small.net;
  const int n = 4;
  Rng rng(4, 0);
  std::vector<float> t(n * 40), s(n * 30), p(n * 20), c(n * 50);
  auto fill = [&](std::vector<float>& v, double scale) {
    for (auto& x : v) x = static_cast<float>(rng.Uniform(-scale, scale));
  };
  testing::TempDir dir;
  config::CheckpointManifest manifest;
  manifest.mutable_config()->mutable_network()->CopyFrom(net);
  ExportDeployablePolicy(dir.File("student.policy"), manifest, learner.ExportDeployable());
  DeployablePolicy policy = DeployablePolicy::Load(dir.File("student.policy"));
  ASSERT_EQ(policy.observation_dim(), 30);
  ASSERT_EQ(policy.action_dim(), 29);
  ASSERT_EQ(policy.latent_dim(), 16);
  fill(t, 2);
  fill(s, 3);
  fill(p, 1);
  fill(c, 2);
  std::vector<float> reference(n * 29);
  learner.ActDeterministic(ObsBatch{t.data(), s.data(), p.data(), c.data()}, true, reference.data());
  double worst = 0;
  for (int i = 0; i < n; ++i) {
    std::vector<float> out(29);
    policy.Act(s.data() + i * 30, out.data());
    for (int j = 0; j < 29; ++j) worst = std::max(worst, std::abs(static_cast<double>(out[j] - reference[i * 29 + j])));
  }
  EXPECT_LT(worst, 1e-5);
}

// observation.encoder_hidden_blocks: the hidden privileged columns do not
// reach the teacher (through its latent); the others do, and without the
// mask the same columns would.
TEST(RmaEncoder, HiddenPrivilegedColumnsDoNotMoveTheTeacherAndTheOthersDo) {
  LearnerDims dims;
  dims.teacher_obs = 12;
  dims.privileged_obs = 10;
  dims.critic_obs = 22;
  dims.actions = 5;
  config::NetworkConfig net;
  net.add_actor_hidden(32);
  net.add_critic_hidden(16);
  net.add_encoder_hidden(16);
  net.set_latent_dim(8);
  const int n = 3;
  LearnerDims hidden = dims;
  hidden.encoder_hidden_inputs = {2, 3, 4};
  RmaLearner open(net, config::PpoConfig(), dims, n, 5, 1), masked(net, config::PpoConfig(), hidden, n, 5, 1);
  Rng rng(3, 0);
  std::vector<float> t(n * 12), p(n * 10), c(n * 22), a(n * 5);
  for (auto* v : {&t, &p, &c}) {
    for (auto& x : *v) x = static_cast<float>(rng.Uniform(-1, 1));
  }
  // The same weights and statistics in both (the masked learner's are the open one's).
  open.Act(ObsBatch{t.data(), nullptr, p.data(), c.data()}, a.data());
  masked.ImportTensors(open.ExportTensors(), "open learner");
  auto act = [&](RmaLearner& l, const std::vector<float>& priv) {
    std::vector<float> out(n * 5);
    l.ActDeterministic(ObsBatch{t.data(), nullptr, priv.data(), c.data()}, false, out.data());
    return out;
  };
  auto max_diff = [](const std::vector<float>& x, const std::vector<float>& y) {
    double d = 0;
    for (size_t i = 0; i < x.size(); ++i) d = std::max(d, std::abs(static_cast<double>(x[i] - y[i])));
    return d;
  };
  auto shifted = [&](int column) {
    std::vector<float> q = p;
    for (int r = 0; r < n; ++r) q[r * 10 + column] += 3.0f;
    return q;
  };
  for (int column : {2, 3, 4}) {
    EXPECT_EQ(max_diff(act(masked, p), act(masked, shifted(column))), 0.0) << "hidden column " << column;
    EXPECT_GT(max_diff(act(open, p), act(open, shifted(column))), 1e-4) << "open column " << column;
  }
  for (int column : {0, 5, 9}) {
    EXPECT_GT(max_diff(act(masked, p), act(masked, shifted(column))), 1e-4) << "seen column " << column;
  }
  LearnerDims bad = dims;
  bad.encoder_hidden_inputs = {10};
  EXPECT_THROW(RmaLearner(net, config::PpoConfig(), bad, n, 5, 1), Error);
}

}  // namespace
}  // namespace heft

// The error budget of reduced-precision weights (heft export --precision),
// on the shipped G1 student: its actions against float32 on 10,000
// observations recorded from its own rollouts, and its tracking closed loop.
#include <filesystem>

#include <gtest/gtest.h>

#include "heft/common/paths.h"
#include "heft/eval/precision_check.h"
#include "heft/eval/rollout.h"
#include "heft/rl/deployable_policy.h"
#include "tests/sim/sim_test_util.h"

namespace heft {
namespace {

using testing::LoadRobot;

TEST(QuantizedStudent, Fp16StaysWithinTheActionBudgetOnRecordedObservationsAndTracksLikeFp32) {
  const std::string path = SourcePath("models/g1/policies/student.policy");
  ASSERT_TRUE(std::filesystem::exists(path)) << path;
  auto robot = LoadRobot("g1");
  const Checkpoint policy = ReadCheckpoint(path);
  auto motions = PrecisionCheckClips(*robot, 26);  // 26 x 400 steps
  const std::vector<float> obs = RecordStudentObservations(policy, path, robot, motions, 10000);
  const int dim = DeployablePolicy::FromCheckpoint(policy, path).observation_dim();
  ASSERT_EQ(obs.size(), 10000u * dim);

  // Every kernel this CPU has stays within the budget.
  for (GemvKernel k : {GemvKernel::kBaseline, GemvKernel::kAvx2, GemvKernel::kAvx512}) {
    if (!CpuSupports(k)) continue;
    const PrecisionError e = MeasurePrecisionError(policy, path, config::FLOAT16, obs, k);
    EXPECT_LE(e.max_action_error, 1e-3) << GemvKernelName(k);
  }
  const GemvKernel kernel = SelectGemvKernel();
  const PrecisionError fp16 = MeasurePrecisionError(policy, path, config::FLOAT16, obs, kernel);
  EXPECT_EQ(fp16.observations, 10000);
  EXPECT_GT(fp16.max_action_error, 0.0);  // the weights did change
  EXPECT_LE(fp16.max_action_error, 1e-3) << "mean " << fp16.mean_action_error;
  const PrecisionError int8 = MeasurePrecisionError(policy, path, config::INT8_ROW_SCALED, obs, kernel);
  std::printf("on %d recorded observations (%s kernel): fp16 max %.2e mean %.2e; int8 max %.2e mean %.2e\n",
              fp16.observations, GemvKernelName(kernel), fp16.max_action_error, fp16.mean_action_error,
              int8.max_action_error, int8.mean_action_error);
  EXPECT_GT(int8.max_action_error, fp16.max_action_error);  // coarser grid, larger error

  // Closed loop: the same clips, float32 and float16 weights.
  auto track = [&](config::TensorEncoding encoding) {
    Checkpoint c = policy;
    QuantizeDeployable(encoding, &c.manifest, &c.tensors);
    DeployablePolicy student = DeployablePolicy::FromCheckpoint(c, path, kernel);
    const int nj = robot->num_joints();
    return EvaluatePolicy(policy.manifest.config().env_config(), robot, motions, [&](const VectorEnv& env, float* a) {
      for (int i = 0; i < env.num_envs(); ++i) {
        student.Act(env.student_obs() + static_cast<size_t>(i) * dim, a + static_cast<size_t>(i) * nj);
      }
    });
  };
  const EvalMetrics m32 = track(config::FLOAT32), m16 = track(config::FLOAT16);
  std::printf("closed loop on %zu clips: fp32 success %.3f MPJPE local %.5f m; fp16 success %.3f MPJPE local %.5f m\n",
              motions->size(), m32.success, m32.mpjpe_local_m, m16.success, m16.mpjpe_local_m);
  EXPECT_GT(m32.mpjpe_local_m, 0.0);
  EXPECT_NEAR(m16.mpjpe_local_m, m32.mpjpe_local_m, 1e-3);
}

}  // namespace
}  // namespace heft

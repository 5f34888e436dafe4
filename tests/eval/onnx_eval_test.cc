// heft eval and the gateway take heft's ONNX export as they take its .policy
// file: the shipped G1 student as ONNX loads for G1, acts as the .policy
// does on the env's own observations, and is refused for another robot or
// an env whose student layout differs.
#include <filesystem>

#include <gtest/gtest.h>

#include "heft/common/paths.h"
#include "heft/eval/policy.h"
#include "heft/eval/precision_check.h"
#include "heft/rl/deployable_policy.h"
#include "heft/rl/onnx_policy.h"
#include "tests/sim/sim_test_util.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

using testing::LoadRobot;

TEST(OnnxEval, TheShippedStudentAsOnnxActsAsItsPolicyFileAndOnlyForItsRobot) {
  const std::string path = SourcePath("models/g1/policies/student.policy");
  ASSERT_TRUE(std::filesystem::exists(path)) << path;
  const Checkpoint policy = ReadCheckpoint(path);
  testing::TempDir dir;
  const std::string onnx = dir.File("student.onnx");
  WriteOnnxPolicy(onnx, OnnxPolicyFromCheckpoint(policy, path));

  auto g1 = LoadRobot("g1");
  auto motions = PrecisionCheckClips(*g1, 2);
  const std::vector<float> obs = RecordStudentObservations(policy, path, g1, motions, 300);
  DeployablePolicy native = DeployablePolicy::FromCheckpoint(policy, path, GemvKernel::kBaseline);
  DeployablePolicy from_onnx = DeployablePolicy::Load(onnx, GemvKernel::kBaseline);
  const int dim = native.observation_dim();
  ASSERT_EQ(from_onnx.observation_dim(), dim);
  std::vector<float> a(29), b(29);
  for (size_t r = 0; r * dim < obs.size(); ++r) {
    native.Act(obs.data() + r * dim, a.data());
    from_onnx.Act(obs.data() + r * dim, b.data());
    ASSERT_EQ(a, b) << "observation " << r;
  }

  EXPECT_EQ(LoadEvalPolicy(onnx, *g1)->kind(), "deployable");
  const std::string other = testing::ErrorOf([&] { LoadEvalPolicy(onnx, *LoadRobot("l7")); });
  EXPECT_NE(other.find(onnx), std::string::npos) << other;
  EXPECT_NE(other.find("robot 'g1', but --robot is 'l7'"), std::string::npos) << other;

  // A manifest whose layout is not its env config's.
  OnnxMlpPolicy edited = OnnxPolicyFromCheckpoint(policy, path);
  edited.manifest.mutable_config()->mutable_env_config()->mutable_observation()->set_previous_actions(3);
  WriteOnnxPolicy(dir.File("edited.onnx"), edited);
  const std::string layout = testing::ErrorOf([&] { LoadEvalPolicy(dir.File("edited.onnx"), *g1); });
  EXPECT_NE(layout.find("student layout differs"), std::string::npos) << layout;
}

}  // namespace
}  // namespace heft

// heft eval and the gateway take heft's ONNX export as they take its .policy
// file: the shipped G1 student as ONNX loads for G1, acts as the .policy
// does on the env's own observations, and is refused for another robot or
// an env whose student layout differs.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>

#include <gtest/gtest.h>

#include "heft/common/paths.h"
#include "heft/eval/peer_policy.h"
#include "heft/eval/policy.h"
#include "heft/eval/precision_check.h"
#include "heft/eval/sweep.h"
#include "heft/onnx.pb.h"
#include "heft/rl/deployable_policy.h"
#include "heft/rl/onnx_policy.h"
#include "heft/sim/env_config.h"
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

// A peer's observation, read back through probe graphs whose actions are
// their inputs (tests/rl/onnx_reference.py make-probe): the reference joint
// positions where BeyondMimic's command term starts, then the anchor
// orientation (identity when the robot stands in the reference's pose, as
// after a reset) and the base angular velocity. The deploy.yaml and the
// ONNX metadata give the same observation; bad deployments are errors.
TEST(PeerPolicy, TheObservationHoldsTheReferenceAndTheAnchorOrientationWhereBeyondMimicPutsThem) {
  testing::TempDir dir;
  const std::string script = SourcePath("tests/rl/onnx_reference.py");
  ASSERT_EQ(std::system(("/usr/bin/python3 " + script + " make-probe " + dir.path()).c_str()), 0)
      << "needs Debian's python3-onnx and python3-numpy (scripts/setup)";
  auto g1 = LoadRobot("g1");
  config::EnvConfig env_config = LoadEnvConfig(SourcePath("configs/env/g1_tracking.textproto"));
  env_config.set_num_envs(1);
  env_config.set_num_threads(1);
  auto motions = PrecisionCheckClips(*g1, 1);
  for (const std::string& deploy : {std::string(), dir.File("deploy.yaml")}) {
    for (const char* probe : {"probe.onnx", "probe_ori.onnx"}) {
      PeerEval peer = LoadPeerEval(dir.File(probe), deploy, *g1, env_config);
      EXPECT_EQ(peer.policy->kind(), "peer");
      EXPECT_EQ(peer.robot->kp()[0], 99.1);  // the peer's gains, not the RobotSpec's
      EXPECT_EQ(peer.robot->default_pos()[3], 0.0);
      VectorEnv env(peer.policy->env_config(), peer.robot, motions);
      env.set_auto_reset(false);
      env.ResetEnv(0, 0, 0);
      std::vector<float> a(29);
      peer.policy->Act(env, a.data());
      const Clip& raw = *(*motions)[0].raw;
      const FrameView ref = ClipFrame(raw, 0);
      if (std::string(probe) == "probe.onnx") {
        for (int j = 0; j < 29; ++j) EXPECT_NEAR(a[j], ref.joint_pos[j], 2e-5) << deploy << " joint " << j;
      } else {
        const float identity[6] = {1, 0, 0, 1, 0, 0};
        for (int k = 0; k < 6; ++k) EXPECT_NEAR(a[k], identity[k], 1e-4) << deploy << " anchor ori " << k;
        const Vec3 w = QuatFromWxyz(ref.root_quat).conjugate() * Vec3From(ref.root_ang_vel);
        for (int k = 0; k < 3; ++k) EXPECT_NEAR(a[6 + k], w[k], 1e-3) << deploy << " base ang vel " << k;
      }
    }
  }

  // After some steps: the command's velocity half against the clip, and a
  // scaled joint_pos_rel around a non-zero default pose plus the previous
  // actions two steps back (history 2, oldest first, zero after a reset).
  {
    PeerEval vel = LoadPeerEval(dir.File("probe_vel.onnx"), "", *g1, env_config);
    VectorEnv env(vel.policy->env_config(), vel.robot, motions);
    env.set_auto_reset(false);
    env.ResetEnv(0, 0, 0);
    std::vector<float> a(29);
    for (int step = 0; step < 6; ++step) {
      vel.policy->Act(env, a.data());
      const FrameView ref = ClipFrame(*(*motions)[0].raw, env.env(0).frame());
      for (int j = 0; j < 29; ++j) ASSERT_NEAR(a[j], ref.joint_vel[j], 2e-5) << "step " << step << " joint " << j;
      std::fill(a.begin(), a.end(), 0.0f);
      env.Step(a.data());
    }
  }
  {
    PeerEval hist = LoadPeerEval(dir.File("probe_hist.onnx"), dir.File("deploy_hist.yaml"), *g1, env_config);
    EXPECT_EQ(hist.robot->default_pos()[5], 0.1);
    VectorEnv env(hist.policy->env_config(), hist.robot, motions);
    env.set_auto_reset(false);
    env.ResetEnv(0, 0, 0);
    std::vector<std::vector<float>> actions;
    std::vector<float> a(29);
    for (int step = 0; step < 6; ++step) {
      const mjData* data = env.env(0).data();
      std::vector<float> qrel(29);
      for (int j = 0; j < 29; ++j) qrel[j] = 0.5f * static_cast<float>(data->qpos[hist.robot->joint_qpos_adr()[j]] - 0.1);
      hist.policy->Act(env, a.data());
      for (int j = 0; j < 29; ++j) {
        const float two_back = step >= 2 ? actions[step - 2][j] : 0.0f;
        ASSERT_NEAR(a[j], qrel[j] + two_back, 5e-5) << "step " << step << " joint " << j;
      }
      actions.push_back(a);  // what the policy remembers: its raw output
      for (auto& x : a) x *= 0.1f;  // the env gets small steps (the probe is no controller)
      env.Step(a.data());
    }
  }

  // Bad deployments: each names the file and the field.
  auto yaml_with = [&](const std::string& from, const std::string& to) {
    std::ifstream in(dir.File("deploy.yaml"));
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    text.replace(at, from.size(), to);
    std::ofstream(dir.File("bad.yaml")) << text;
    return testing::ErrorOf([&] { LoadPeerEval(dir.File("probe.onnx"), dir.File("bad.yaml"), *g1, env_config); });
  };
  std::string err = yaml_with("joint_ids_map: [0, 1,", "joint_ids_map: [1, 0,");
  EXPECT_NE(err.find("field joint_ids_map: entry 0 is 1"), std::string::npos) << err;
  err = yaml_with("  last_action:", "  height_scan: {history_length: 1}\n  last_action:");
  EXPECT_NE(err.find("observation term 'height_scan' is not supported"), std::string::npos) << err;
  err = yaml_with("last_action: {clip: null, scale: null, history_length: 1}",
                  "last_action: {clip: null, scale: null, history_length: 2}");
  EXPECT_NE(err.find("give 183 inputs"), std::string::npos) << err;
  EXPECT_NE(err.find("takes 154"), std::string::npos) << err;
  err = yaml_with("stiffness: [99.1, ", "stiffness: [");
  EXPECT_NE(err.find("field stiffness: 28 values; expected 29"), std::string::npos) << err;
  err = yaml_with("joint_names: [.*]", "joint_names: [left_hip_roll_joint, left_hip_pitch_joint]");
  EXPECT_NE(err.find("joint order differs"), std::string::npos) << err;
  EXPECT_NE(err.find("'left_hip_roll_joint' where g1 has 'left_hip_pitch_joint'"), std::string::npos) << err;
  // A deploy.yaml that names no joints, for a graph without joint_names
  // metadata: nothing shows the joint order.
  {
    std::ifstream in(dir.File("probe.onnx"), std::ios::binary);
    onnx::ModelProto m;
    ASSERT_TRUE(m.ParseFromIstream(&in));
    m.clear_metadata_props();
    std::ofstream out(dir.File("anonymous.onnx"), std::ios::binary);
    ASSERT_TRUE(m.SerializeToOstream(&out));
  }
  err = testing::ErrorOf([&] { LoadPeerEval(dir.File("anonymous.onnx"), dir.File("deploy.yaml"), *g1, env_config); });
  EXPECT_NE(err.find("nothing names the policy's joints"), std::string::npos) << err;
  err = yaml_with("step_dt: 0.02", "step_dt: 0.013");
  EXPECT_NE(err.find("step_dt 0.013 s: not a whole number"), std::string::npos) << err;
  err = yaml_with("observations:", "observations: 7\nx:");
  EXPECT_NE(err.find("bad.yaml"), std::string::npos) << err;
  // A peer policy for another robot: its joints are not L7's.
  err = testing::ErrorOf([&] {
    LoadPeerEval(dir.File("probe.onnx"), "", *LoadRobot("l7"), LoadEnvConfig(SourcePath("configs/env/l7_tracking.textproto")));
  });
  EXPECT_NE(err.find("metadata_props 'joint_names'"), std::string::npos) << err;
  EXPECT_NE(err.find("joint order differs from l7's RobotSpec"), std::string::npos) << err;
  // heft's own export is not run as a peer.
  const std::string student = SourcePath("models/g1/policies/student.policy");
  WriteOnnxPolicy(dir.File("student.onnx"), OnnxPolicyFromCheckpoint(ReadCheckpoint(student), student));
  err = testing::ErrorOf([&] { LoadPeerEval(dir.File("student.onnx"), "", *g1, env_config); });
  EXPECT_NE(err.find("run it without --deploy"), std::string::npos) << err;
}

// heft eval --model with a peer's policy: the observation reads the state
// and kinematics of the model the env runs. A byte-identical copy of heft's
// g1.xml gives the same rollouts, and so does a copy with an inert body
// (a slide joint, no contacts) ahead of the robot, which shifts every qpos
// and qvel address by one: read through heft's model's addresses, the
// observation would be off by a joint. A copy with another knee armature
// gives other rollouts, so the second run did run on the other model.
TEST(PeerPolicy, RunsOnAnotherMjcfOfTheRobotAndACopyGivesTheSameRollouts) {
  testing::TempDir dir;
  const std::string script = SourcePath("tests/rl/onnx_reference.py");
  ASSERT_EQ(std::system(("/usr/bin/python3 " + script + " make-probe " + dir.path()).c_str()), 0);
  auto g1 = LoadRobot("g1");
  config::EnvConfig env_config = LoadEnvConfig(SourcePath("configs/env/g1_tracking.textproto"));
  PeerEval peer = LoadPeerEval(dir.File("probe_hist.onnx"), dir.File("deploy_hist.yaml"), *g1, env_config);
  std::ifstream in(g1->mjcf_path());
  const std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::string heavier = xml, shifted = xml;
  const std::string knee = "<joint name=\"left_knee_joint\"";
  ASSERT_NE(heavier.find(knee), std::string::npos);
  heavier.insert(heavier.find(knee) + knee.size(), " armature=\"0.5\"");
  const std::string pelvis = "<body name=\"pelvis\"";
  ASSERT_NE(shifted.find(pelvis), std::string::npos);
  shifted.insert(shifted.find(pelvis),
                 "<body name=\"inert_marker\" pos=\"3 3 0.5\"><joint name=\"inert_slide\" type=\"slide\" "
                 "axis=\"1 0 0\"/><inertial pos=\"0 0 0\" mass=\"0.1\" diaginertia=\"1e-4 1e-4 1e-4\"/><geom "
                 "type=\"sphere\" size=\"0.05\" contype=\"0\" conaffinity=\"0\"/></body>\n    ");
  // heft's g1.xml has no asset files, so copies load from anywhere.
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir.File(name)) << text;
    return dir.File(name);
  };
  auto copy = RobotModel::OnOtherMjcf(*peer.robot, write("g1_copy.xml", xml));
  auto moved = RobotModel::OnOtherMjcf(*peer.robot, write("g1_shifted.xml", shifted));
  auto other = RobotModel::OnOtherMjcf(*peer.robot, write("g1_heavier_knee.xml", heavier));
  EXPECT_EQ(copy->kp()[0], 99.1) << "the other model keeps the peer's gains";
  ASSERT_EQ(moved->root_qpos_adr(), g1->root_qpos_adr() + 1);
  ASSERT_EQ(moved->joint_dof_adr()[0], g1->joint_dof_adr()[0] + 1);
  auto motions = PrecisionCheckClips(*g1, 2);
  RolloutOptions ro;
  ro.num_threads = 1;
  auto run = [&](std::shared_ptr<const RobotModel> robot) {
    return RunPayloadSweep(peer.policy->env_config(), robot, motions,
                           [&](const VectorEnv& env, float* a) { peer.policy->Act(env, a); }, {0.0}, ro, "probe",
                           "clips", /*keep_rollouts=*/false)
        .rows.at(0)
        .metrics;
  };
  const EvalMetrics base = run(peer.robot), same = run(copy), shifted_run = run(moved), changed = run(other);
  std::printf("[ peer --model ] frames / MPJPE / e_XY: heft %lld / %.6f / %.6f, copy %lld / %.6f, shifted %lld / "
              "%.6f / %.6f, heavier knee %lld / %.6f\n",
              base.frames, base.mpjpe_m, base.final_xy_error_m, same.frames, same.mpjpe_m, shifted_run.frames,
              shifted_run.mpjpe_m, shifted_run.final_xy_error_m, changed.frames, changed.mpjpe_m);
  EXPECT_GT(base.frames, 0);
  EXPECT_EQ(same.frames, base.frames);
  EXPECT_EQ(same.mpjpe_m, base.mpjpe_m);
  EXPECT_EQ(same.final_xy_error_m, base.final_xy_error_m);
  EXPECT_EQ(shifted_run.frames, base.frames);
  EXPECT_NEAR(shifted_run.mpjpe_m, base.mpjpe_m, 1e-6);
  EXPECT_NEAR(shifted_run.final_xy_error_m, base.final_xy_error_m, 1e-6);
  EXPECT_TRUE(changed.mpjpe_m != base.mpjpe_m || changed.frames != base.frames)
      << "a knee armature of 0.5 left every figure as it was: the second run did not use the other model";
  // A model without the peer's anchor body is refused by name.
  std::string no_torso = std::regex_replace(xml, std::regex("\"torso_link\""), "\"chest_link\"");
  auto chestless = RobotModel::OnOtherMjcf(*peer.robot, write("g1_chest.xml", no_torso));
  const std::string err = testing::ErrorOf([&] { PeerObservation check(chestless, peer.deployment); });
  EXPECT_NE(err.find("anchor body 'torso_link' is not a body of g1's model " + dir.File("g1_chest.xml")),
            std::string::npos)
      << err;
}

}  // namespace
}  // namespace heft

// A peer's tracking policy run in heft's sim: an ONNX MLP (heft/rl/
// onnx_policy.h) exported by another stack, with its deployment parameters
// from a deploy.yaml beside it or from the ONNX metadata, read and turned
// into observations by heft/sim/peer_observation.h (the same writer the
// teleop gateway runs). The observation reads heft's sim state and the
// clip's raw stream; the env applies the peer's action mapping and gains.
#pragma once

#include <memory>
#include <string>

#include "heft/eval/policy.h"
#include "heft/rl/onnx_policy.h"
#include "heft/sim/peer_observation.h"

namespace heft {

// What heft/sim/peer_observation.h checks a deployment against, from the
// graph heft read.
PeerGraph PeerGraphOf(const OnnxMlpPolicy& onnx, const std::string& onnx_path);

struct PeerEval {
  std::unique_ptr<EvalPolicy> policy;        // kind "peer"
  std::shared_ptr<const RobotModel> robot;   // PeerRobot: the env must use it
  PeerDeployment deployment;
};

// `heft eval --policy PEER.onnx [--deploy deploy.yaml]`: the policy and the
// robot to run it on. Its env config is `env_config` (heft's tracking env:
// the paper's terminations) with the default-pose action offset, scale
// multiplier 1 and the peer's control rate. Throws heft::Error naming the
// file: heft's own export, a graph with an adapter, a step_dt that is not a
// whole number of physics steps, and LoadPeerDeployment's errors.
PeerEval LoadPeerEval(const std::string& onnx_path, const std::string& deploy_yaml, const RobotModel& robot,
                      const config::EnvConfig& env_config);

}  // namespace heft

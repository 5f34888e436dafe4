// ONNX files of batch-1 MLP policies, read and written without an ONNX
// runtime: heft's own deployable export (heft export --format onnx) and
// peers' tracking policies exported the same plain way (BeyondMimic's
// mjlab and Isaac Lab exports, unitree_rl_mjlab's G1 mimic policy).
//
// The graphs heft reads, one float input [1, N] (or [N], or a symbolic
// batch) and one float output [1, A]:
//   obs -> [Sub(mean)] -> [Div(divisor)] -> [Clip(-c, c)] -> n
//   n -> Gemm -> Elu -> ... -> Gemm -> actions                 (one MLP)
//   n -> Gemm -> Elu -> ... -> Gemm -> latent;
//   Concat(n, latent) -> Gemm -> Elu -> ... -> Gemm -> actions (heft's:
//                                            student actor + adapter)
// Gemm may also be MatMul followed by Add; Identity passes through;
// constants are initializers or Constant nodes; tensor values are inline
// (raw_data or float_data) or in an external data file beside the model.
// Any other op, an Elu with alpha other than 1, a Gemm with transA, alpha or
// beta other than the defaults, or a non-float tensor is an error naming the
// node (or tensor) and the file. Default-domain opsets 11 to 18 are read.
//
// heft writes opset 17 (IR version 8), the weights in an external data file
// NAME.data beside NAME (as the peers do), and metadata_props carrying the
// robot's joint names, default joint positions, kp/kd, action scales and
// offset, the observation layout, the control rate and the whole training
// manifest ("heft_manifest", text format), which DeployablePolicy::Load
// needs to run it as a heft student.
#pragma once

#include <limits>
#include <map>
#include <string>
#include <vector>

#include "heft/rl/checkpoint.h"
#include "heft/train.pb.h"

namespace heft {

// Whether `path` names an ONNX file (by its ".onnx" extension).
bool IsOnnxPath(const std::string& path);

// The networks and normalizer an ONNX MLP graph computes:
// n = clip((obs - mean) / divisor, -clip, clip);
// action = actor([n, adapter(n)]) with an adapter, else actor(n).
struct OnnxMlpPolicy {
  struct Layer {
    int in = 0, out = 0;
    std::vector<float> weight;  // row-major [out][in]
    std::vector<float> bias;    // [out]
  };
  std::vector<float> mean;     // [N]; zeros without a Sub
  std::vector<float> divisor;  // [N]; ones without a Div
  double clip = std::numeric_limits<double>::infinity();
  // ELU between layers, none after the last.
  std::vector<Layer> adapter, actor;
  int observation_dim() const { return static_cast<int>(mean.size()); }
  int action_dim() const { return actor.empty() ? 0 : actor.back().out; }
  int latent_dim() const { return adapter.empty() ? 0 : adapter.back().out; }

  // What the file says about itself.
  int64_t ir_version = 0;
  int64_t opset = 0;
  std::string producer;
  std::string input_name, output_name;
  std::map<std::string, std::string> metadata;
  // heft's export: the training manifest from metadata "heft_manifest".
  bool has_heft_manifest = false;
  config::CheckpointManifest manifest;
};

// Whether the ONNX model at `path` is heft's export (its metadata holds
// "heft_manifest"): the model proto alone, its weights not read.
bool IsHeftOnnxExport(const std::string& path);

// Reads an ONNX MLP policy (see above). Throws heft::Error naming the file
// and the node, tensor or field on anything it cannot read.
OnnxMlpPolicy ReadOnnxPolicy(const std::string& path);

// The deployable subset of a heft checkpoint (student actor, adapter and
// student normalizer, float32: heft export --format onnx refuses other
// precisions) as an ONNX MLP, normalized as DeployablePolicy does.
// `metadata` adds to the keys heft writes itself ("heft_manifest",
// "producer").
OnnxMlpPolicy OnnxPolicyFromCheckpoint(const Checkpoint& deployable, const std::string& source);

// Writes `policy` to `path`: the graph, and every tensor of at least
// kOnnxExternalBytes bytes in path + ".data" (external data, as peers'
// exports); `external_data` false keeps all of them inline. Writes
// policy.metadata and, if policy.has_heft_manifest, the manifest.
constexpr size_t kOnnxExternalBytes = 1024;
void WriteOnnxPolicy(const std::string& path, const OnnxMlpPolicy& policy, bool external_data = true);

}  // namespace heft

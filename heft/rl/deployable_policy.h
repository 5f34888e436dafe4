// The deployable controller: student actor + adapter (+ the student's
// observation normalizer), exported from a training checkpoint and run at
// batch 1 with matrix-vector products whose kernel is picked at run time
// (heft/rl/gemv.h). No libtorch: this is what the robot PC loads. The same
// runtime computes a training checkpoint's teacher mean for the WPC expert
// (TeacherFromCheckpoint), so the labeler links no libtorch either. With
// float32 weights its output matches the training-time forward pass within
// 1e-5; with float16 or int8 weights (heft export --precision) it computes
// the rounded weights' products in float32 (to float32 rounding, in the
// kernel's accumulation order).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "heft/rl/checkpoint.h"
#include "heft/rl/gemv.h"
#include "heft/rl/onnx_policy.h"

namespace heft {

class DeployablePolicy {
 public:
  // Loads an export (see ExportDeployablePolicy; or heft's ONNX export, a
  // ".onnx" path, see heft/rl/onnx_policy.h) for `kernel` (default:
  // SelectGemvKernel()). An ONNX file without heft's training manifest (a
  // peer's policy) is refused: nothing says which observation it expects. Throws heft::Error naming the file and tensor on
  // anything missing or inconsistent: a weight matrix stored neither as the
  // manifest's deploy_weights nor as FLOAT32, a network's largest matrix not
  // stored as deploy_weights, a bias or normalizer tensor not FLOAT32.
  static DeployablePolicy Load(const std::string& path);
  static DeployablePolicy Load(const std::string& path, GemvKernel kernel);
  static DeployablePolicy FromCheckpoint(const Checkpoint& checkpoint, const std::string& source);
  static DeployablePolicy FromCheckpoint(const Checkpoint& checkpoint, const std::string& source, GemvKernel kernel);
  // Any ONNX MLP policy (float32 weights), a peer's included; its manifest
  // is the file's heft_manifest, or empty.
  static DeployablePolicy FromOnnx(const OnnxMlpPolicy& policy, const std::string& source, GemvKernel kernel);
  // A training checkpoint's teacher (any phase carries it), torch-free: the
  // observation is the teacher's and the privileged one side by side,
  // [t, p], each with its own normalizer; action = pi_T([t_n, E_p(p_n * m)])
  // with m zero on `encoder_hidden_inputs` (privileged columns, the
  // observation.encoder_hidden_blocks of the env it trained in) and one
  // elsewhere, as RmaLearner's teacher mean computes it (within 1e-5). A
  // teacher without an encoder (latent_dim 0) takes [t] alone and ignores
  // the mask. Throws heft::Error naming `source` and the tensor on anything
  // missing or inconsistent (a deployable export: no teacher), and a hidden
  // column outside the privileged observation.
  static DeployablePolicy TeacherFromCheckpoint(const Checkpoint& checkpoint, const std::string& source,
                                                const std::vector<int>& encoder_hidden_inputs, GemvKernel kernel);

  int observation_dim() const { return obs_dim_; }
  int action_dim() const { return action_dim_; }
  int latent_dim() const { return latent_dim_; }
  const config::CheckpointManifest& manifest() const { return manifest_; }
  GemvKernel kernel() const { return kernel_; }
  // The weight matrices' encoding (the manifest's deploy_weights).
  config::TensorEncoding precision() const { return manifest_.deploy_weights(); }
  // Weight bytes one Act reads (the matrices as packed for the kernel).
  size_t weight_bytes() const;

  // action = pi_S([o_n, E_a(o_n)]), o_n = clip((o - mu) / (sqrt(var) + 0.01))
  // (an ONNX policy: its own normalizer and clip, pi_S(o_n) without an
  // adapter; a teacher: see TeacherFromCheckpoint).
  // Allocation-free; not thread-safe (scratch buffers).
  void Act(const float* observation, float* action);
  // Reads every cache line of the weights, so that an Act soon after finds
  // them in cache (the gateway calls it shortly before each tick; between
  // 50 Hz ticks other traffic can evict them). Allocation-free.
  void Prefetch();

 private:
  struct Layer {
    int in = 0, out = 0;
    PackedMatrix weight;
    std::vector<float> bias;
  };
  static std::vector<Layer> LoadMlp(const Checkpoint& c, const std::string& prefix, const std::string& source,
                                    GemvKernel kernel);
  void RunMlp(const std::vector<Layer>& mlp, const float* in, float* out);
  // The checkpoint's manifest, `kernel`, and its networks with prefixes
  // `actor` and (if the checkpoint has it) `adapter`.
  static DeployablePolicy WithNetworks(const Checkpoint& c, const std::string& source, GemvKernel kernel,
                                       const std::string& actor, const std::string& adapter);
  // Appends checkpoint normalizer `name` (its .mean and .var, `dim` each)
  // to mean_ and inv_std_.
  void AppendNormalizer(const Checkpoint& c, const std::string& name, int dim, const std::string& source);
  // Sizes, the actor's input check and the scratch buffers, once the
  // layers and the normalizer are in place.
  void Finish(const std::string& source);

  config::CheckpointManifest manifest_;
  GemvKernel kernel_ = GemvKernel::kBaseline;
  int obs_dim_ = 0, action_dim_ = 0, latent_dim_ = 0;
  // The actor reads the first actor_obs_dim_ normalized inputs and the
  // latent; the adapter (a teacher's encoder) the ones from adapter_offset_
  // on, times adapter_mask_ (empty: all ones). A student: obs_dim_, 0.
  int actor_obs_dim_ = 0, adapter_offset_ = 0;
  std::vector<float> adapter_mask_, adapter_in_;
  double clip_ = 10.0;
  std::vector<float> mean_, inv_std_;
  std::vector<Layer> adapter_, actor_;
  std::vector<float> normalized_, actor_in_, scratch_a_, scratch_b_;
  volatile float prefetch_sink_ = 0;
};

// The -march the inference was compiled for (HEFT_DEPLOY_MARCH), or
// "portable".
const char* DeployablePolicyMarch();

// A weight matrix holding fewer than 1/kSmallMatrixFraction of the weights
// of its network's (student actor's or adapter's) largest one stays
// float32 at any precision: the output layers and the small late layers of
// a funnel network cost few of the bytes, and per weight they move the
// action most. On the shipped G1 student (observations recorded on three
// clip seeds), fp16 everywhere moved an action by up to 1.7e-3; with
// matrices under 1/8 of the largest kept float32, 8.3e-4 to 1.16e-3; under
// 1/4 (its first layers alone reduced), 4.9e-4 to 7.6e-4 (docs/teleop.md).
constexpr int64_t kSmallMatrixFraction = 4;

// The encoding the weight matrix `name` of a deployable subset is stored
// in at `precision` (FLOAT32 for what is not a deployed weight matrix).
config::TensorEncoding DeployedEncoding(const std::map<std::string, HostTensor>& tensors, const std::string& name,
                                        config::TensorEncoding precision);

// Rounds every weight matrix of a deployable subset (the student actor's
// and the adapter's "*.weight" tensors) onto the grid DeployedEncoding
// gives it (QuantizeTensor) and records `encoding` as the manifest's
// deploy_weights. Biases and the normalizer stay float32.
void QuantizeDeployable(config::TensorEncoding encoding, config::CheckpointManifest* manifest,
                        std::map<std::string, HostTensor>* tensors);

// "fp32", "fp16", "int8" <-> FLOAT32, FLOAT16, INT8_ROW_SCALED. The parser
// throws heft::Error naming `field` and the value.
config::TensorEncoding ParsePrecision(const std::string& value, const std::string& field);
const char* PrecisionName(config::TensorEncoding encoding);

// Writes the student, adapter and normalizer of `tensors` (from
// RmaLearner::ExportDeployable) with `manifest` as a checkpoint-format file.
void ExportDeployablePolicy(const std::string& path, const config::CheckpointManifest& manifest,
                            const std::map<std::string, HostTensor>& tensors);

}  // namespace heft

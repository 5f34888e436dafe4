// The deployable controller: student actor + adapter (+ the student's
// observation normalizer), exported from a training checkpoint and run at
// batch 1 with Eigen matrix-vector products. No libtorch: this is what the
// robot PC loads. Its output matches the training-time forward pass within
// 1e-5.
#pragma once

#include <string>
#include <vector>

#include "heft/rl/checkpoint.h"

namespace heft {

class DeployablePolicy {
 public:
  // Loads an export (see ExportDeployablePolicy). Throws heft::Error naming
  // the file and tensor on anything missing or inconsistent.
  static DeployablePolicy Load(const std::string& path);
  static DeployablePolicy FromCheckpoint(const Checkpoint& checkpoint, const std::string& source);

  int observation_dim() const { return obs_dim_; }
  int action_dim() const { return action_dim_; }
  int latent_dim() const { return latent_dim_; }
  const config::CheckpointManifest& manifest() const { return manifest_; }

  // action = pi_S([o_n, E_a(o_n)]), o_n = clip((o - mu) / (sqrt(var) + 0.01)).
  // Allocation-free; not thread-safe (scratch buffers).
  void Act(const float* observation, float* action);

 private:
  struct Layer {
    int in = 0, out = 0;
    std::vector<float> weight;  // [out][in] row-major
    std::vector<float> bias;
  };
  static std::vector<Layer> LoadMlp(const Checkpoint& c, const std::string& prefix, const std::string& source);
  void RunMlp(const std::vector<Layer>& mlp, const float* in, float* out);

  config::CheckpointManifest manifest_;
  int obs_dim_ = 0, action_dim_ = 0, latent_dim_ = 0;
  double clip_ = 10.0;
  std::vector<float> mean_, inv_std_;
  std::vector<Layer> adapter_, actor_;
  std::vector<float> normalized_, actor_in_, scratch_a_, scratch_b_;
};

// The -march the inference was compiled for (HEFT_DEPLOY_MARCH), or
// "portable".
const char* DeployablePolicyMarch();

// Writes the student, adapter and normalizer of `tensors` (from
// RmaLearner::ExportDeployable) with `manifest` as a checkpoint-format file.
void ExportDeployablePolicy(const std::string& path, const config::CheckpointManifest& manifest,
                            const std::map<std::string, HostTensor>& tensors);

}  // namespace heft

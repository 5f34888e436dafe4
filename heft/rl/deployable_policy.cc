#include "heft/rl/deployable_policy.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Core>

#include "heft/common/error.h"

namespace heft {
namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

}  // namespace

std::vector<DeployablePolicy::Layer> DeployablePolicy::LoadMlp(const Checkpoint& c, const std::string& prefix,
                                                               const std::string& source) {
  // torch Sequential: Linear at even indices, ELU between.
  std::vector<Layer> layers;
  for (int index = 0;; index += 2) {
    const std::string w = prefix + std::to_string(index) + ".weight";
    if (!c.tensors.count(w)) break;
    const HostTensor& wt = c.Get(w, source);
    if (wt.shape.size() != 2) ThrowError("{}: tensor '{}' is not a matrix", source, w);
    Layer l;
    l.out = static_cast<int>(wt.shape[0]);
    l.in = static_cast<int>(wt.shape[1]);
    l.weight = wt.data;
    l.bias = c.Get(prefix + std::to_string(index) + ".bias", source, {wt.shape[0]}).data;
    if (!layers.empty() && layers.back().out != l.in) {
      ThrowError("{}: layer '{}' takes {} inputs but the previous layer gives {}", source, w, l.in, layers.back().out);
    }
    layers.push_back(std::move(l));
  }
  if (layers.empty()) ThrowError("{}: no '{}0.weight' tensor (not a deployable export?)", source, prefix);
  return layers;
}

DeployablePolicy DeployablePolicy::Load(const std::string& path) { return FromCheckpoint(ReadCheckpoint(path), path); }

DeployablePolicy DeployablePolicy::FromCheckpoint(const Checkpoint& c, const std::string& source) {
  DeployablePolicy p;
  p.manifest_ = c.manifest;
  p.actor_ = LoadMlp(c, "student_actor.", source);
  const bool has_adapter = c.tensors.count("adapter.0.weight") > 0;
  if (has_adapter) p.adapter_ = LoadMlp(c, "adapter.", source);
  p.obs_dim_ = has_adapter ? p.adapter_.front().in : p.actor_.front().in;
  p.latent_dim_ = has_adapter ? p.adapter_.back().out : 0;
  if (p.actor_.front().in != p.obs_dim_ + p.latent_dim_) {
    ThrowError("{}: student actor takes {} inputs; observation {} + latent {} expected", source, p.actor_.front().in,
               p.obs_dim_, p.latent_dim_);
  }
  p.action_dim_ = p.actor_.back().out;
  const auto& mean = c.Get("student_norm.mean", source, {p.obs_dim_}).data;
  const auto& var = c.Get("student_norm.var", source, {p.obs_dim_}).data;
  p.mean_ = mean;
  p.inv_std_.resize(p.obs_dim_);
  // The training normalizer: (x - mu) / (sqrt(var) + 0.01).
  for (int i = 0; i < p.obs_dim_; ++i) p.inv_std_[i] = 1.0f / (std::sqrt(var[i]) + 0.01f);
  p.clip_ = c.manifest.config().network().observation_clip();
  size_t widest = 0;
  for (const auto* mlp : {&p.adapter_, &p.actor_}) {
    for (const auto& l : *mlp) widest = std::max(widest, static_cast<size_t>(std::max(l.in, l.out)));
  }
  p.normalized_.resize(p.obs_dim_);
  p.actor_in_.resize(p.obs_dim_ + p.latent_dim_);
  p.scratch_a_.resize(widest);
  p.scratch_b_.resize(widest);
  return p;
}

void DeployablePolicy::RunMlp(const std::vector<Layer>& mlp, const float* in, float* out) {
  const float* x = in;
  for (size_t k = 0; k < mlp.size(); ++k) {
    const Layer& l = mlp[k];
    const bool last = k + 1 == mlp.size();
    float* y = last ? out : (x == scratch_a_.data() ? scratch_b_.data() : scratch_a_.data());
    // y = W x + b (matrix-vector, the batch-1 fast path)
    Eigen::Map<const RowMatrix> w(l.weight.data(), l.out, l.in);
    Eigen::Map<const Eigen::VectorXf> xv(x, l.in);
    Eigen::Map<Eigen::VectorXf> yv(y, l.out);
    yv.noalias() = w * xv;
    yv += Eigen::Map<const Eigen::VectorXf>(l.bias.data(), l.out);
    if (!last) {
      // ELU: x > 0 ? x : exp(x) - 1
      for (int i = 0; i < l.out; ++i) y[i] = y[i] > 0 ? y[i] : std::expm1(y[i]);
    }
    x = y;
  }
}

void DeployablePolicy::Act(const float* observation, float* action) {
  const float c = static_cast<float>(clip_);
  for (int i = 0; i < obs_dim_; ++i) {
    normalized_[i] = std::clamp((observation[i] - mean_[i]) * inv_std_[i], -c, c);
  }
  std::copy(normalized_.begin(), normalized_.end(), actor_in_.begin());
  if (latent_dim_ > 0) RunMlp(adapter_, normalized_.data(), actor_in_.data() + obs_dim_);
  RunMlp(actor_, actor_in_.data(), action);
}

const char* DeployablePolicyMarch() {
#ifdef HEFT_DEPLOY_MARCH_NAME
  return HEFT_DEPLOY_MARCH_NAME;
#else
  return "portable";
#endif
}

void ExportDeployablePolicy(const std::string& path, const config::CheckpointManifest& manifest,
                            const std::map<std::string, HostTensor>& tensors) {
  Checkpoint c;
  c.manifest = manifest;
  c.tensors = tensors;
  WriteCheckpoint(path, c);
}

}  // namespace heft

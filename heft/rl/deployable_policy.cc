#include "heft/rl/deployable_policy.h"

#include <algorithm>
#include <cmath>

#include "heft/common/error.h"

namespace heft {
namespace {

// "student_actor." or "adapter." for a deployed weight matrix, else "".
std::string DeployedNetwork(const std::string& name) {
  if (name.size() <= 7 || name.compare(name.size() - 7, 7, ".weight") != 0) return "";
  for (const char* prefix : {"student_actor.", "adapter."}) {
    if (name.rfind(prefix, 0) == 0) return prefix;
  }
  return "";
}

// The most weights a matrix of `network` holds.
int64_t LargestOf(const std::map<std::string, HostTensor>& tensors, const std::string& network) {
  int64_t largest = 0;
  for (const auto& [name, t] : tensors) {
    if (DeployedNetwork(name) == network) largest = std::max(largest, t.numel());
  }
  return largest;
}

}  // namespace

config::TensorEncoding DeployedEncoding(const std::map<std::string, HostTensor>& tensors, const std::string& name,
                                        config::TensorEncoding precision) {
  const std::string network = DeployedNetwork(name);
  const auto it = tensors.find(name);
  if (network.empty() || it == tensors.end()) return config::FLOAT32;
  return it->second.numel() * kSmallMatrixFraction < LargestOf(tensors, network) ? config::FLOAT32 : precision;
}

std::vector<DeployablePolicy::Layer> DeployablePolicy::LoadMlp(const Checkpoint& c, const std::string& prefix,
                                                               const std::string& source, GemvKernel kernel) {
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
    // Each matrix is stored as the header's deploy_weights or as FLOAT32
    // (DeployedEncoding keeps small ones wide; the file's per-tensor
    // encoding is the record), and a network's largest matrix as
    // deploy_weights.
    const config::TensorEncoding header = c.manifest.deploy_weights();
    const bool largest = wt.numel() == LargestOf(c.tensors, prefix);
    if (wt.encoding != header && (wt.encoding != config::FLOAT32 || largest)) {
      ThrowError("{}: tensor '{}' is stored as {}, but the header's deploy_weights is {}{}", source, w,
                 config::TensorEncoding_Name(wt.encoding), config::TensorEncoding_Name(header),
                 c.manifest.has_deploy_weights() ? "" : " (absent: FLOAT32)");
    }
    const config::TensorEncoding want = wt.encoding;
    l.weight = PackedMatrix(source + ": " + w, kernel, want, l.out, l.in, wt.data.data(), wt.row_scale);
    const std::string b = prefix + std::to_string(index) + ".bias";
    if (c.tensors.count(b) && c.tensors.at(b).encoding != config::FLOAT32) {
      ThrowError("{}: tensor '{}' is stored as {}; biases stay FLOAT32", source, b,
                 config::TensorEncoding_Name(c.tensors.at(b).encoding));
    }
    l.bias = c.Get(prefix + std::to_string(index) + ".bias", source, {wt.shape[0]}).data;
    if (!layers.empty() && layers.back().out != l.in) {
      ThrowError("{}: layer '{}' takes {} inputs but the previous layer gives {}", source, w, l.in, layers.back().out);
    }
    layers.push_back(std::move(l));
  }
  if (layers.empty()) ThrowError("{}: no '{}0.weight' tensor (not a deployable export?)", source, prefix);
  return layers;
}

DeployablePolicy DeployablePolicy::WithNetworks(const Checkpoint& c, const std::string& source, GemvKernel kernel,
                                                const std::string& actor, const std::string& adapter) {
  DeployablePolicy p;
  p.manifest_ = c.manifest;
  p.kernel_ = kernel;
  p.actor_ = LoadMlp(c, actor, source, kernel);
  if (c.tensors.count(adapter + "0.weight")) p.adapter_ = LoadMlp(c, adapter, source, kernel);
  return p;
}

void DeployablePolicy::AppendNormalizer(const Checkpoint& c, const std::string& name, int dim,
                                        const std::string& source) {
  for (const char* field : {".mean", ".var"}) {
    const std::string t = name + field;
    if (c.tensors.count(t) && c.tensors.at(t).encoding != config::FLOAT32) {
      ThrowError("{}: tensor '{}' is stored as {}; the normalizer stays FLOAT32", source, t,
                 config::TensorEncoding_Name(c.tensors.at(t).encoding));
    }
  }
  const auto& mean = c.Get(name + ".mean", source, {dim}).data;
  const auto& var = c.Get(name + ".var", source, {dim}).data;
  mean_.insert(mean_.end(), mean.begin(), mean.end());
  // The training normalizer: (x - mu) / (sqrt(var) + 0.01).
  for (int i = 0; i < dim; ++i) inv_std_.push_back(1.0f / (std::sqrt(var[i]) + 0.01f));
}

DeployablePolicy DeployablePolicy::Load(const std::string& path) { return Load(path, SelectGemvKernel()); }

DeployablePolicy DeployablePolicy::Load(const std::string& path, GemvKernel kernel) {
  if (IsOnnxPath(path)) {
    const OnnxMlpPolicy onnx = ReadOnnxPolicy(path);
    if (!onnx.has_heft_manifest) {
      ThrowError("{}: an ONNX policy without heft's training manifest (metadata_props 'heft_manifest'), so nothing "
                 "says which observation it expects: heft runs its own ONNX exports (heft export --format onnx) here; a "
                 "peer's policy runs in heft eval (--policy PEER.onnx [--deploy deploy.yaml])",
                 path);
    }
    return FromOnnx(onnx, path, kernel);
  }
  return FromCheckpoint(ReadCheckpoint(path), path, kernel);
}

DeployablePolicy DeployablePolicy::FromCheckpoint(const Checkpoint& c, const std::string& source) {
  return FromCheckpoint(c, source, SelectGemvKernel());
}

DeployablePolicy DeployablePolicy::FromCheckpoint(const Checkpoint& c, const std::string& source, GemvKernel kernel) {
  DeployablePolicy p = WithNetworks(c, source, kernel, "student_actor.", "adapter.");
  const bool has_adapter = !p.adapter_.empty();
  const int obs_dim = has_adapter ? p.adapter_.front().in : p.actor_.front().in;
  p.AppendNormalizer(c, "student_norm", obs_dim, source);
  p.clip_ = c.manifest.config().network().observation_clip();
  p.Finish(source);
  return p;
}

DeployablePolicy DeployablePolicy::TeacherFromCheckpoint(const Checkpoint& c, const std::string& source,
                                                         const std::vector<int>& encoder_hidden_inputs,
                                                         GemvKernel kernel) {
  if (!c.tensors.count("teacher_actor.0.weight")) {
    ThrowError("{}: no 'teacher_actor.0.weight' tensor: a training checkpoint is needed (any phase carries the "
               "teacher); a deployable export (heft export) carries only the student",
               source);
  }
  DeployablePolicy p = WithNetworks(c, source, kernel, "teacher_actor.", "encoder.");
  const bool has_encoder = !p.adapter_.empty();
  const int latent = has_encoder ? p.adapter_.back().out : 0;
  const int teacher_dim = p.actor_.front().in - latent;
  const int privileged_dim = has_encoder ? p.adapter_.front().in : 0;
  if (teacher_dim <= 0) {
    ThrowError("{}: tensor 'teacher_actor.0.weight' takes {} inputs, no more than the encoder's latent {}", source,
               p.actor_.front().in, latent);
  }
  p.AppendNormalizer(c, "teacher_norm", teacher_dim, source);
  if (has_encoder) p.AppendNormalizer(c, "privileged_norm", privileged_dim, source);
  p.actor_obs_dim_ = teacher_dim;
  p.adapter_offset_ = teacher_dim;
  // Without an encoder nothing reads the privileged inputs, and the mask
  // has nothing to hide (as in RmaLearner).
  if (has_encoder && !encoder_hidden_inputs.empty()) {
    p.adapter_mask_.assign(privileged_dim, 1.0f);
    for (int i : encoder_hidden_inputs) {
      if (i < 0 || i >= privileged_dim) {
        ThrowError("{}: hidden encoder input {} is outside the privileged observation ({} inputs)", source, i,
                   privileged_dim);
      }
      p.adapter_mask_[i] = 0.0f;
    }
  }
  p.clip_ = c.manifest.config().network().observation_clip();
  p.Finish(source);
  return p;
}

DeployablePolicy DeployablePolicy::FromOnnx(const OnnxMlpPolicy& o, const std::string& source, GemvKernel kernel) {
  DeployablePolicy p;
  p.manifest_ = o.manifest;
  if (p.manifest_.deploy_weights() != config::FLOAT32) {
    ThrowError("{}: heft_manifest's deploy_weights is {}; ONNX exports carry float32 weights", source,
               config::TensorEncoding_Name(p.manifest_.deploy_weights()));
  }
  p.kernel_ = kernel;
  auto pack = [&](const std::vector<OnnxMlpPolicy::Layer>& layers, const char* network) {
    std::vector<Layer> out;
    for (size_t k = 0; k < layers.size(); ++k) {
      const auto& l = layers[k];
      Layer d;
      d.in = l.in;
      d.out = l.out;
      d.weight = PackedMatrix(fmt::format("{}: {} layer {}", source, network, k), kernel, config::FLOAT32, l.out,
                              l.in, l.weight.data(), {});
      d.bias = l.bias;
      out.push_back(std::move(d));
    }
    return out;
  };
  p.actor_ = pack(o.actor, "actor");
  p.adapter_ = pack(o.adapter, "adapter");
  p.mean_ = o.mean;
  p.inv_std_.resize(o.divisor.size());
  // The same reciprocal FromCheckpoint takes of (sqrt(var) + 0.01), which
  // heft's ONNX export writes as the divisor.
  for (size_t i = 0; i < o.divisor.size(); ++i) p.inv_std_[i] = 1.0f / o.divisor[i];
  p.clip_ = o.clip;
  p.Finish(source);
  return p;
}

void DeployablePolicy::Finish(const std::string& source) {
  obs_dim_ = static_cast<int>(mean_.size());
  // A student (or an ONNX policy): the actor and the adapter both read the
  // whole normalized observation.
  if (actor_obs_dim_ == 0) actor_obs_dim_ = obs_dim_;
  latent_dim_ = adapter_.empty() ? 0 : adapter_.back().out;
  if (!adapter_.empty() && adapter_.front().in != obs_dim_ - adapter_offset_) {
    ThrowError("{}: the adapter takes {} inputs; the normalizer has {}", source, adapter_.front().in,
               obs_dim_ - adapter_offset_);
  }
  if (actor_.front().in != actor_obs_dim_ + latent_dim_) {
    ThrowError("{}: the actor takes {} inputs; observation {} + latent {} expected", source, actor_.front().in,
               actor_obs_dim_, latent_dim_);
  }
  action_dim_ = actor_.back().out;
  // Every input buffer is padded to the kernels' column stride with zeros
  // (RunMlp keeps the pads zero).
  int widest = 0;
  for (const auto* mlp : {&adapter_, &actor_}) {
    for (const auto& l : *mlp) widest = std::max(widest, GemvStride(std::max(l.in, l.out)));
  }
  normalized_.assign(GemvStride(obs_dim_), 0.0f);
  actor_in_.assign(GemvStride(actor_obs_dim_ + latent_dim_), 0.0f);
  // The adapter's input in a buffer of its own when it is not the whole
  // normalized observation (padded, the pads zero, like the others).
  if (!adapter_.empty() && (adapter_offset_ > 0 || !adapter_mask_.empty())) {
    adapter_in_.assign(GemvStride(obs_dim_ - adapter_offset_), 0.0f);
  }
  scratch_a_.assign(widest, 0.0f);
  scratch_b_.assign(widest, 0.0f);
}

size_t DeployablePolicy::weight_bytes() const {
  size_t bytes = 0;
  for (const auto* mlp : {&adapter_, &actor_}) {
    for (const auto& l : *mlp) bytes += l.weight.weight_bytes();
  }
  return bytes;
}

void DeployablePolicy::RunMlp(const std::vector<Layer>& mlp, const float* in, float* out) {
  const float* x = in;
  for (size_t k = 0; k < mlp.size(); ++k) {
    const Layer& l = mlp[k];
    const bool last = k + 1 == mlp.size();
    float* y = last ? out : (x == scratch_a_.data() ? scratch_b_.data() : scratch_a_.data());
    // y = W x + b (matrix-vector, the batch-1 fast path)
    l.weight.Multiply(x, l.bias.data(), y);
    if (!last) {
      // ELU: x > 0 ? x : exp(x) - 1
      for (int i = 0; i < l.out; ++i) y[i] = y[i] > 0 ? y[i] : std::expm1(y[i]);
      // The next layer reads a padded row. Its weights are zero past this
      // layer's outputs, so a stale finite value there adds nothing; the
      // fill keeps a stale non-finite one from making NaN.
      std::fill(y + l.out, y + GemvStride(l.out), 0.0f);
    }
    x = y;
  }
}

void DeployablePolicy::Prefetch() {
  float sum = 0;
  for (const auto* mlp : {&adapter_, &actor_}) {
    for (const auto& l : *mlp) sum += l.weight.Touch();
  }
  prefetch_sink_ = sum;
}

void DeployablePolicy::Act(const float* observation, float* action) {
  const float c = static_cast<float>(clip_);
  for (int i = 0; i < obs_dim_; ++i) {
    normalized_[i] = std::clamp((observation[i] - mean_[i]) * inv_std_[i], -c, c);
  }
  std::copy(normalized_.begin(), normalized_.begin() + actor_obs_dim_, actor_in_.begin());
  if (latent_dim_ > 0) {
    const float* adapter_in = normalized_.data();
    if (!adapter_in_.empty()) {
      const int n = obs_dim_ - adapter_offset_;
      for (int i = 0; i < n; ++i) {
        adapter_in_[i] = normalized_[adapter_offset_ + i] * (adapter_mask_.empty() ? 1.0f : adapter_mask_[i]);
      }
      adapter_in = adapter_in_.data();
    }
    RunMlp(adapter_, adapter_in, actor_in_.data() + actor_obs_dim_);
  }
  RunMlp(actor_, actor_in_.data(), action);
}

const char* DeployablePolicyMarch() {
#ifdef HEFT_DEPLOY_MARCH_NAME
  return HEFT_DEPLOY_MARCH_NAME;
#else
  return "portable";
#endif
}

void QuantizeDeployable(config::TensorEncoding encoding, config::CheckpointManifest* manifest,
                        std::map<std::string, HostTensor>* tensors) {
  std::map<std::string, config::TensorEncoding> target;
  for (const auto& [name, t] : *tensors) {
    if (!DeployedNetwork(name).empty()) target[name] = DeployedEncoding(*tensors, name, encoding);
  }
  for (const auto& [name, e] : target) QuantizeTensor(name, e, &(*tensors)[name]);
  manifest->set_deploy_weights(encoding);
}

config::TensorEncoding ParsePrecision(const std::string& value, const std::string& field) {
  if (value == "fp32") return config::FLOAT32;
  if (value == "fp16") return config::FLOAT16;
  if (value == "int8") return config::INT8_ROW_SCALED;
  ThrowError("{} '{}': expected fp32, fp16 or int8", field, value);
}

const char* PrecisionName(config::TensorEncoding encoding) {
  switch (encoding) {
    case config::FLOAT32: return "fp32";
    case config::FLOAT16: return "fp16";
    case config::INT8_ROW_SCALED: return "int8";
  }
  return "unknown";
}

void ExportDeployablePolicy(const std::string& path, const config::CheckpointManifest& manifest,
                            const std::map<std::string, HostTensor>& tensors) {
  Checkpoint c;
  c.manifest = manifest;
  c.tensors = tensors;
  WriteCheckpoint(path, c);
}

}  // namespace heft

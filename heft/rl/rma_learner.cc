#include "heft/rl/rma_learner.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <cmath>

#include "heft/common/error.h"
#include "heft/rl/blas_threads.h"
#include "heft/rl/gae.h"

namespace heft {
namespace {

using config::TrainConfig;

std::vector<int> OrDefault(const google::protobuf::RepeatedField<int32_t>& v, std::vector<int> fallback) {
  if (v.empty()) return fallback;
  return std::vector<int>(v.begin(), v.end());
}

// MLP with ELU between layers and a linear output. `output_gain` scales the
// output layer's initial weights (0.01 for policy heads, so the initial
// mean action is ~0 and the first updates do not jump: the usual PPO
// initialization).
torch::nn::Sequential Mlp(int in, const std::vector<int>& hidden, int out, double output_gain = 1.0) {
  torch::nn::Sequential seq;
  int prev = in;
  for (int h : hidden) {
    if (h <= 0) ThrowError("network: hidden layer size {} must be > 0", h);
    seq->push_back(torch::nn::Linear(prev, h));
    seq->push_back(torch::nn::ELU());
    prev = h;
  }
  torch::nn::Linear last(prev, out);
  if (output_gain != 1.0) {
    torch::NoGradGuard guard;
    last->weight.mul_(output_gain);
    last->bias.zero_();
  }
  seq->push_back(last);
  return seq;
}

// Empirical observation normalization: running mean and variance
// (Chan et al. parallel update), x_n = clip((x - mu) / (sqrt(var) + 0.01), +-c).
// The 0.01 floor (rsl_rl's) keeps near-constant inputs (reference windows of
// a standing clip, the boot flag) from being blown up into +-c noise.
struct NormalizerImpl : torch::nn::Module {
  explicit NormalizerImpl(int dim, double clip) : clip_(clip) {
    mean = register_buffer("mean", torch::zeros({dim}));
    var = register_buffer("var", torch::ones({dim}));
    count = register_buffer("count", torch::full({1}, 1e-4));
  }
  void Update(const torch::Tensor& x) {
    torch::NoGradGuard guard;
    Merge(x.mean(0), x.var(0, /*unbiased=*/false), static_cast<double>(x.size(0)));
  }
  // Merges a batch's (mean, population variance, count) into the statistics:
  // mu' = mu + delta n / N';  M2' = var c + var_b n + delta^2 c n / N'.
  void Merge(const torch::Tensor& batch_mean, const torch::Tensor& batch_var, double n) {
    torch::NoGradGuard guard;
    const auto total = count + n;
    const auto delta = batch_mean - mean;
    const auto new_mean = mean + delta * n / total;
    const auto m2 = var * count + batch_var * n + delta.pow(2) * count * n / total;
    mean.copy_(new_mean);
    var.copy_(m2 / total);
    count.copy_(total);
  }
  torch::Tensor Normalize(const torch::Tensor& x) const {
    return ((x - mean) / (torch::sqrt(var) + 0.01)).clamp(-clip_, clip_);
  }
  double clip_;
  torch::Tensor mean, var, count;
};
TORCH_MODULE(Normalizer);

// Diagonal Gaussian log-density of `a` under N(mu, std^2), summed over joints.
torch::Tensor LogProb(const torch::Tensor& a, const torch::Tensor& mu, const torch::Tensor& log_std) {
  // log N = -((a - mu)^2 / (2 std^2)) - log std - 0.5 log(2 pi)
  const auto var = torch::exp(2 * log_std);
  return (-(a - mu).pow(2) / (2 * var) - log_std - 0.5 * std::log(2 * M_PI)).sum(-1);
}

// Entropy of the diagonal Gaussian: sum(log std + 0.5 log(2 pi e)).
torch::Tensor Entropy(const torch::Tensor& log_std, int64_t rows) {
  return (log_std + 0.5 * std::log(2 * M_PI * M_E)).sum().expand({rows});
}

// PPO's clipped surrogate: -mean(min(r A, clip(r, 1 - eps, 1 + eps) A)).
torch::Tensor ClippedSurrogateLoss(const torch::Tensor& ratio, const torch::Tensor& advantages, double eps) {
  return -torch::min(ratio * advantages, torch::clamp(ratio, 1 - eps, 1 + eps) * advantages).mean();
}

// Mean over rows of ||z_hat - z||^2 (Eq. adapt_loss).
torch::Tensor AdapterLossOf(const torch::Tensor& z_hat, const torch::Tensor& z) {
  return (z_hat - z).pow(2).sum(-1).mean();
}

torch::Tensor FromHost(const float* data, int64_t rows, int64_t cols) {
  return torch::from_blob(const_cast<float*>(data), {rows, cols}, torch::kFloat32).clone();
}

}  // namespace

struct RmaLearner::Impl {
  config::NetworkConfig net;
  config::PpoConfig ppo;
  LearnerDims dims;
  int num_envs = 0;
  int latent = 0;
  int torch_threads = 1;
  TrainConfig::Phase phase = TrainConfig::TEACHER;
  double learning_rate = 1e-3;
  // This learner's own random stream (action noise, minibatch order), so
  // that building another learner (an evaluation's) never moves it.
  at::Generator generator;

  // Networks.
  torch::nn::Sequential teacher_actor{nullptr}, student_actor{nullptr}, critic{nullptr};
  torch::nn::Sequential encoder{nullptr}, adapter{nullptr};
  // 1 for each privileged column the encoder sees, 0 for a hidden one;
  // undefined when it sees them all.
  torch::Tensor encoder_input_mask;
  torch::Tensor teacher_log_std, student_log_std;
  Normalizer teacher_norm{nullptr}, student_norm{nullptr}, privileged_norm{nullptr}, critic_norm{nullptr};
  // Adam over NamedTrainableParameters(), each tensor with its checkpoint name
  // (its state is exported and restored by that name).
  std::unique_ptr<torch::optim::Adam> optimizer;
  std::vector<std::pair<std::string, torch::Tensor>> optimized;
  TrainConfig::Phase optimizer_phase = TrainConfig::TEACHER;  // the phase it was made for
  // Whether the last ImportTensors restored the optimizer's state.
  bool optimizer_restored = false;

  // Rollout storage [T][N][...], normalized inputs.
  int step = 0;
  torch::Tensor s_teacher, s_student, s_privileged, s_critic, s_actions, s_log_prob, s_values, s_mu;
  // Per-sample advantage weights pi_prox / pi_behaviour of the next update
  // (decoupled_off_policy; undefined: 1).
  torch::Tensor s_off_policy_weight;
  torch::Tensor last_off_policy_weight;  // the last update's, for tests
  std::vector<float> rewards, values;
  std::vector<uint8_t> dones;

  // Distributed mode: V(s_T) per column and the batch's pending normalizer
  // statistics (sum of x and x^2 and count per group).
  std::vector<float> segment_last_values;
  int segment_columns = 0;
  struct PendingStats {
    torch::Tensor sum, sum_sq;
    double count = 0;
    // Sums in float64: sum_sq / n - mean^2 cancels badly in float32.
    void Add(const torch::Tensor& x) {
      const auto xd = x.to(torch::kFloat64);
      const auto s1 = xd.sum(0), s2 = xd.pow(2).sum(0);
      if (!sum.defined()) {
        sum = s1;
        sum_sq = s2;
      } else {
        sum += s1;
        sum_sq += s2;
      }
      count += static_cast<double>(x.size(0));
    }
    // Precomputed sums over `rows` rows (float64).
    void AddSums(const double* s1, const double* s2, int dim, double rows) {
      const auto t1 = torch::from_blob(const_cast<double*>(s1), {dim}, torch::kFloat64);
      const auto t2 = torch::from_blob(const_cast<double*>(s2), {dim}, torch::kFloat64);
      if (!sum.defined()) {
        sum = t1.clone();
        sum_sq = t2.clone();
      } else {
        sum += t1;
        sum_sq += t2;
      }
      count += rows;
    }
    void MergeInto(Normalizer& norm) {
      if (count <= 0 || !norm) return;
      const auto m = sum / count;
      norm->Merge(m.to(torch::kFloat32), (sum_sq / count - m.pow(2)).clamp_min(0.0).to(torch::kFloat32), count);
      *this = PendingStats();
    }
  };
  PendingStats pending_teacher, pending_student, pending_privileged, pending_critic;

  bool has_student() const { return dims.student_obs > 0; }
  bool has_latent() const { return dims.privileged_obs > 0 && latent > 0; }

  void Build(uint64_t seed) {
    generator = at::detail::createCPUGenerator(seed);
    // Weight initialization draws from torch's global stream: seed it for
    // this build, then put it back as it was.
    // (Not locked: torch's own calls below take the generator's mutex.)
    at::Generator global = at::detail::getDefaultCPUGenerator();  // a handle on the same stream
    const at::Tensor global_state = global.get_state();
    torch::manual_seed(seed);
    const int a = dims.actions;
    latent = dims.privileged_obs > 0 ? net.latent_dim() : 0;
    const auto actor_hidden = OrDefault(net.actor_hidden(), {256, 256, 128});
    const auto critic_hidden = OrDefault(net.critic_hidden(), {256, 256, 128});
    const auto encoder_hidden = OrDefault(net.encoder_hidden(), {128});
    const auto adapter_hidden = OrDefault(net.adapter_hidden(), {256, 128});
    teacher_actor = Mlp(dims.teacher_obs + latent, actor_hidden, a, 0.01);
    critic = Mlp(dims.critic_obs, critic_hidden, 1);
    if (has_latent()) encoder = Mlp(dims.privileged_obs, encoder_hidden, latent);
    if (!dims.encoder_hidden_inputs.empty()) {
      encoder_input_mask = torch::ones({dims.privileged_obs});
      for (int i : dims.encoder_hidden_inputs) encoder_input_mask[i] = 0.0f;
    }
    if (has_student()) {
      student_actor = Mlp(dims.student_obs + latent, actor_hidden, a, 0.01);
      if (has_latent()) adapter = Mlp(dims.student_obs, adapter_hidden, latent);
    }
    // Joint-specific initial noise.
    std::vector<float> std0(a, 1.0f);
    if (net.init_noise_std_size() == 1) {
      std::fill(std0.begin(), std0.end(), static_cast<float>(net.init_noise_std(0)));
    } else if (net.init_noise_std_size() == a) {
      for (int j = 0; j < a; ++j) std0[j] = static_cast<float>(net.init_noise_std(j));
    } else if (net.init_noise_std_size() != 0) {
      ThrowError("network.init_noise_std: {} values; expected 1 or {} (one per joint)", net.init_noise_std_size(), a);
    }
    for (float s : std0) {
      if (!(s > 0)) ThrowError("network.init_noise_std: {} must be > 0", s);
    }
    teacher_log_std = torch::log(torch::tensor(std0)).requires_grad_(true);
    student_log_std = teacher_log_std.detach().clone().requires_grad_(true);
    const double clip = net.observation_clip();
    teacher_norm = Normalizer(dims.teacher_obs, clip);
    critic_norm = Normalizer(dims.critic_obs, clip);
    if (dims.privileged_obs > 0) privileged_norm = Normalizer(dims.privileged_obs, clip);
    if (has_student()) student_norm = Normalizer(dims.student_obs, clip);
    learning_rate = ppo.learning_rate();
    AllocateStorage();
    MakeOptimizer();
    global.set_state(global_state);
  }

  void AllocateStorage() {
    const int64_t t = ppo.rollout_length(), n = num_envs;
    s_teacher = torch::zeros({t, n, dims.teacher_obs});
    s_critic = torch::zeros({t, n, dims.critic_obs});
    if (dims.privileged_obs > 0) s_privileged = torch::zeros({t, n, dims.privileged_obs});
    if (has_student()) s_student = torch::zeros({t, n, dims.student_obs});
    s_actions = torch::zeros({t, n, dims.actions});
    s_mu = torch::zeros({t, n, dims.actions});
    s_log_prob = torch::zeros({t, n});
    s_values = torch::zeros({t, n});
    rewards.assign(static_cast<size_t>(t * n), 0.0f);
    values.assign(static_cast<size_t>(t * n), 0.0f);
    dones.assign(static_cast<size_t>(t * n), 0);
    segment_last_values.assign(static_cast<size_t>(n), 0.0f);
    segment_columns = 0;
    step = 0;
  }

  // The phase's trainable parameters with their checkpoint names.
  std::vector<std::pair<std::string, torch::Tensor>> NamedTrainableParameters() const {
    std::vector<std::pair<std::string, torch::Tensor>> p;
    auto add = [&](const char* prefix, const torch::nn::Sequential& m) {
      if (m) {
        for (auto& t : m->named_parameters()) p.emplace_back(prefix + t.key(), t.value());
      }
    };
    switch (phase) {
      case TrainConfig::TEACHER:
        add("teacher_actor.", teacher_actor);
        add("encoder.", encoder);
        add("critic.", critic);
        p.emplace_back("teacher_log_std", teacher_log_std);
        break;
      case TrainConfig::ADAPTER:
        add("adapter.", adapter);
        add("student_actor.", student_actor);
        break;
      case TrainConfig::STUDENT:
        add("student_actor.", student_actor);
        add("adapter.", adapter);
        add("critic.", critic);
        p.emplace_back("student_log_std", student_log_std);
        break;
      default:
        break;
    }
    return p;
  }

  // A fresh Adam for the phase's trainable parameters.
  void MakeOptimizer() {
    optimized = NamedTrainableParameters();
    std::vector<torch::Tensor> params;
    for (const auto& [name, p] : optimized) params.push_back(p);
    optimizer = std::make_unique<torch::optim::Adam>(params, torch::optim::AdamOptions(learning_rate));
    optimizer_phase = phase;
    optimizer_restored = false;
  }

  // torch::optim::Adam's state of `p` (keyed by its TensorImpl, created at
  // its first step): nullptr before that.
  torch::optim::AdamParamState* AdamStateOf(const torch::Tensor& p) const {
    auto& states = optimizer->state();
    const auto it = states.find(c10::guts::to_string(p.unsafeGetTensorImpl()));
    return it == states.end() ? nullptr : static_cast<torch::optim::AdamParamState*>(it->second.get());
  }
  void SetAdamState(const torch::Tensor& p, int64_t steps, torch::Tensor exp_avg, torch::Tensor exp_avg_sq) {
    auto state = std::make_unique<torch::optim::AdamParamState>();
    state->step(steps);
    state->exp_avg(std::move(exp_avg));
    state->exp_avg_sq(std::move(exp_avg_sq));
    optimizer->state()[c10::guts::to_string(p.unsafeGetTensorImpl())] = std::move(state);
  }

  void SetLearningRate(double lr) {
    learning_rate = lr;
    for (auto& group : optimizer->param_groups()) static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
  }

  // z = E_p(priv) (or an empty tensor without a latent).
  torch::Tensor Latent(const torch::Tensor& privileged) {
    if (!has_latent()) return torch::Tensor();
    return encoder->forward(encoder_input_mask.defined() ? privileged * encoder_input_mask : privileged);
  }
  torch::Tensor AdapterLatent(const torch::Tensor& student) {
    return has_latent() ? adapter->forward(student) : torch::Tensor();
  }
  static torch::Tensor Cat(const torch::Tensor& obs, const torch::Tensor& z) {
    return z.defined() ? torch::cat({obs, z}, -1) : obs;
  }
  torch::Tensor TeacherMean(const torch::Tensor& teacher, const torch::Tensor& privileged) {
    return teacher_actor->forward(Cat(teacher, Latent(privileged)));
  }
  torch::Tensor StudentMean(const torch::Tensor& student, const torch::Tensor& z_hat) {
    return student_actor->forward(Cat(student, z_hat));
  }
  // The policy that acts (Act, Sample) and whose std and means the
  // rollout's samples carry.
  bool acting_student() const {
    return phase == TrainConfig::STUDENT ||
           (phase == TrainConfig::ADAPTER && ppo.adapter_rollout() == config::PpoConfig::STUDENT_ACTS);
  }
};

RmaLearner::RmaLearner(const config::NetworkConfig& network, const config::PpoConfig& ppo, const LearnerDims& dims,
                       int num_envs, uint64_t seed, int torch_threads)
    : impl_(std::make_unique<Impl>()) {
  if (dims.teacher_obs <= 0 || dims.critic_obs <= 0 || dims.actions <= 0) {
    ThrowError("learner: observation and action sizes must be > 0 (teacher {}, critic {}, actions {})",
               dims.teacher_obs, dims.critic_obs, dims.actions);
  }
  if (ppo.rollout_length() < 1 || ppo.epochs() < 1 || ppo.minibatches() < 1) {
    ThrowError("ppo: rollout_length {}, epochs {}, minibatches {} must all be >= 1", ppo.rollout_length(), ppo.epochs(),
               ppo.minibatches());
  }
  for (int i : dims.encoder_hidden_inputs) {
    if (i < 0 || i >= dims.privileged_obs) {
      ThrowError("learner: encoder hidden input {} is outside the {} privileged inputs", i, dims.privileged_obs);
    }
  }
  if (!(ppo.max_off_policy_weight() >= 1.0)) {
    ThrowError("ppo: max_off_policy_weight {} must be >= 1 (it caps pi_prox / pi_behaviour)", ppo.max_off_policy_weight());
  }
  at::set_num_threads(std::max(1, torch_threads));
  impl_->torch_threads = std::max(1, torch_threads);
  impl_->net = network;
  impl_->ppo = ppo;
  impl_->dims = dims;
  impl_->num_envs = num_envs;
  impl_->Build(seed);
}

RmaLearner::~RmaLearner() = default;

const LearnerDims& RmaLearner::dims() const { return impl_->dims; }
config::TrainConfig::Phase RmaLearner::phase() const { return impl_->phase; }
bool RmaLearner::acting_student() const { return impl_->acting_student(); }

void RmaLearner::SetPhase(config::TrainConfig::Phase phase) {
  auto& im = *impl_;
  if (phase != TrainConfig::TEACHER && !im.has_student()) {
    ThrowError("learner: phase {} needs a student observation", TrainConfig::Phase_Name(phase));
  }
  if (phase == TrainConfig::ADAPTER && im.phase == TrainConfig::TEACHER) {
    // The student starts from the teacher's exploration noise.
    torch::NoGradGuard guard;
    im.student_log_std.copy_(im.teacher_log_std);
  }
  const bool same = phase == im.phase && im.optimizer_phase == phase && im.optimizer != nullptr;
  im.phase = phase;
  im.step = 0;
  // The same phase keeps the optimizer (and a state ImportTensors restored).
  if (!same) im.MakeOptimizer();
}

void RmaLearner::ResetLearningRate() {
  impl_->SetLearningRate(impl_->ppo.learning_rate());
}

double RmaLearner::learning_rate() const { return impl_->learning_rate; }

std::vector<float> RmaLearner::RecordedRewardsForTesting() const { return impl_->rewards; }

void RmaLearner::Act(const ObsBatch& obs, float* actions) {
  auto& im = *impl_;
  HEFT_CHECK(im.step < im.ppo.rollout_length(), "Act past a full rollout; call Update");
  torch::NoGradGuard guard;
  // Acting batches are small: one BLAS thread, whose pool then does not
  // spin on the cores the env steps on next.
  SetBlasThreads(1);
  const int64_t n = im.num_envs;
  auto teacher = FromHost(obs.teacher, n, im.dims.teacher_obs);
  auto critic = FromHost(obs.critic, n, im.dims.critic_obs);
  im.teacher_norm->Update(teacher);
  im.critic_norm->Update(critic);
  teacher = im.teacher_norm->Normalize(teacher);
  critic = im.critic_norm->Normalize(critic);
  torch::Tensor privileged, student;
  if (im.dims.privileged_obs > 0) {
    privileged = FromHost(obs.privileged, n, im.dims.privileged_obs);
    im.privileged_norm->Update(privileged);
    privileged = im.privileged_norm->Normalize(privileged);
  }
  if (im.has_student()) {
    student = FromHost(obs.student, n, im.dims.student_obs);
    im.student_norm->Update(student);
    // The teacher phase only gathers the student's statistics (for the
    // adapter phase): its rows are neither normalized nor stored.
    student = im.phase == TrainConfig::TEACHER ? torch::Tensor() : im.student_norm->Normalize(student);
  }
  torch::Tensor mu, log_std;
  if (im.acting_student()) {
    mu = im.StudentMean(student, im.AdapterLatent(student));
    log_std = im.student_log_std;
  } else {
    mu = im.TeacherMean(teacher, privileged);
    log_std = im.teacher_log_std;
  }
  // a ~ N(mu, std^2)
  const auto a = mu + torch::exp(log_std) * torch::randn(mu.sizes(), im.generator, mu.options());
  const int t = im.step;
  im.s_teacher[t].copy_(teacher);
  im.s_critic[t].copy_(critic);
  if (privileged.defined()) im.s_privileged[t].copy_(privileged);
  if (student.defined()) im.s_student[t].copy_(student);
  im.s_actions[t].copy_(a);
  im.s_mu[t].copy_(mu);
  im.s_log_prob[t].copy_(LogProb(a, mu, log_std));
  std::memcpy(actions, a.contiguous().data_ptr<float>(), sizeof(float) * n * im.dims.actions);
}

void RmaLearner::Record(const float* rewards, const uint8_t* terminated, const uint8_t* truncated,
                        const float* final_critic_obs) {
  auto& im = *impl_;
  const int64_t n = im.num_envs;
  const size_t base = static_cast<size_t>(im.step) * n;
  bool any_timeout = false;
  for (int64_t i = 0; i < n; ++i) {
    im.rewards[base + i] = static_cast<float>(rewards[i] * im.ppo.reward_scale());
    im.dones[base + i] = (terminated[i] || truncated[i]) ? 1 : 0;
    any_timeout |= truncated[i] && !terminated[i];
  }
  if (any_timeout && final_critic_obs != nullptr) {
    // Time-outs bootstrap: r_t += gamma V(s_final).
    torch::NoGradGuard guard;
    const auto v = im.critic->forward(im.critic_norm->Normalize(FromHost(final_critic_obs, n, im.dims.critic_obs)))
                       .squeeze(-1).contiguous();
    const float* vp = v.data_ptr<float>();
    for (int64_t i = 0; i < n; ++i) {
      if (truncated[i] && !terminated[i]) im.rewards[base + i] += static_cast<float>(im.ppo.gamma() * vp[i]);
    }
  }
  ++im.step;
}

bool RmaLearner::RolloutFull() const { return impl_->step >= impl_->ppo.rollout_length(); }

UpdateStats RmaLearner::Update(const ObsBatch& last_obs) {
  auto& im = *impl_;
  HEFT_CHECK(RolloutFull(), "Update before the rollout is full");
  SetBlasThreads(im.torch_threads);
  const int64_t n = im.num_envs;
  // GAE with V(s_T) from the observation after the rollout.
  std::vector<float> last_values(n);
  {
    torch::NoGradGuard guard;
    // V(s_t) of the rollout, one batch (Act does not evaluate the critic).
    const int64_t total = im.ppo.rollout_length() * n;
    const auto values = im.critic->forward(im.s_critic.reshape({total, -1})).reshape({im.ppo.rollout_length(), n});
    im.s_values.copy_(values);
    std::memcpy(im.values.data(), im.s_values.contiguous().data_ptr<float>(), sizeof(float) * total);
    const auto v = im.critic->forward(im.critic_norm->Normalize(FromHost(last_obs.critic, n, im.dims.critic_obs)))
                       .squeeze(-1).contiguous();
    std::memcpy(last_values.data(), v.data_ptr<float>(), sizeof(float) * n);
  }
  return UpdateWithLastValues(last_values);
}

UpdateStats RmaLearner::UpdateWithLastValues(const std::vector<float>& last_values) {
  auto& im = *impl_;
  SetBlasThreads(im.torch_threads);
  const int64_t t_len = im.ppo.rollout_length(), n = im.num_envs, total = t_len * n;
  std::vector<float> advantages(total), returns(total);
  ComputeGae(static_cast<int>(t_len), static_cast<int>(n), im.rewards.data(), im.values.data(), im.dones.data(),
             last_values.data(), im.ppo.gamma(), im.ppo.lambda(), advantages.data(), returns.data());
  auto adv = torch::from_blob(advantages.data(), {total}, torch::kFloat32).clone();
  auto ret = torch::from_blob(returns.data(), {total}, torch::kFloat32).clone();
  // Advantage normalization over the batch.
  adv = (adv - adv.mean()) / (adv.std() + 1e-8);
  if (im.s_off_policy_weight.defined()) {
    // Decoupled PPO: w * min(r A, clip(r) A) = min(r (w A), clip(r) (w A)) for w >= 0.
    adv = adv * im.s_off_policy_weight.reshape({total});
    im.last_off_policy_weight = std::move(im.s_off_policy_weight);
    im.s_off_policy_weight = torch::Tensor();
  }

  auto flat = [&](const torch::Tensor& x) { return x.defined() ? x.reshape({total, -1}) : x; };
  // The teacher phase's loss reads no student rows (none are stored).
  const auto teacher = flat(im.s_teacher), critic = flat(im.s_critic), privileged = flat(im.s_privileged),
             student = im.phase == TrainConfig::TEACHER ? torch::Tensor() : flat(im.s_student),
             actions = flat(im.s_actions), old_mu = flat(im.s_mu);
  const auto old_log_prob = im.s_log_prob.reshape({total});
  const auto old_values = im.s_values.reshape({total});

  // The policy's std at rollout time (shared by all samples).
  const auto rollout_teacher_log_std = im.teacher_log_std.detach().clone();
  const auto rollout_student_log_std = im.student_log_std.detach().clone();
  UpdateStats stats;
  int batches = 0;
  const int64_t mb = std::max<int64_t>(1, total / im.ppo.minibatches());
  const double eps = im.ppo.clip();
  for (int epoch = 0; epoch < im.ppo.epochs(); ++epoch) {
    double epoch_kl = 0;
    int epoch_batches = 0;
    const auto perm = torch::randperm(total, im.generator, torch::TensorOptions().dtype(torch::kLong));
    for (int64_t start = 0; start + mb <= total; start += mb) {
      const auto idx = perm.slice(0, start, start + mb);
      auto take = [&](const torch::Tensor& x) { return x.defined() ? x.index_select(0, idx) : x; };
      const auto b_teacher = take(teacher), b_critic = take(critic), b_priv = take(privileged),
                 b_student = take(student), b_actions = take(actions), b_old_mu = take(old_mu);
      const auto b_old_lp = old_log_prob.index_select(0, idx), b_old_v = old_values.index_select(0, idx);
      const auto b_adv = adv.index_select(0, idx), b_ret = ret.index_select(0, idx);

      torch::Tensor loss;
      if (im.phase == TrainConfig::ADAPTER) {
        // L = w * ||z_hat - z||^2 + ||mu_S(o_S, z_hat) - mu_T||^2 (clone).
        torch::Tensor z, mu_teacher;
        {
          torch::NoGradGuard guard;
          z = im.Latent(b_priv);
          mu_teacher = im.teacher_actor->forward(Impl::Cat(b_teacher, z));
        }
        const auto z_hat = im.AdapterLatent(b_student);
        const auto adapter_loss = z.defined() ? AdapterLossOf(z_hat, z) : torch::zeros({});
        const auto mu_student = im.StudentMean(b_student, z_hat.defined() ? z_hat.detach() : z_hat);
        const auto imitation = (mu_student - mu_teacher).pow(2).sum(-1).mean();
        loss = im.ppo.adapter_loss_weight() * adapter_loss + imitation;
        stats.adapter_loss += adapter_loss.item<double>();
        stats.imitation_loss += imitation.item<double>();
      } else {
        torch::Tensor mu, log_std, adapter_loss;
        if (im.phase == TrainConfig::TEACHER) {
          mu = im.TeacherMean(b_teacher, b_priv);
          log_std = im.teacher_log_std;
        } else {
          const auto z_hat = im.AdapterLatent(b_student);
          mu = im.StudentMean(b_student, z_hat.defined() ? z_hat.detach() : z_hat);
          log_std = im.student_log_std;
          if (z_hat.defined()) adapter_loss = AdapterLossOf(z_hat, im.Latent(b_priv).detach());
        }
        const auto log_prob = LogProb(b_actions, mu, log_std);
        // r = exp(log pi - log pi_old)
        const auto ratio = torch::exp(log_prob - b_old_lp);
        // L_clip = -mean(min(r A, clip(r, 1 - eps, 1 + eps) A))
        const auto surrogate = ClippedSurrogateLoss(ratio, b_adv, eps);
        const auto value = im.critic->forward(b_critic).squeeze(-1);
        torch::Tensor value_loss;
        if (im.ppo.clip_value_loss()) {
          // V_clip = V_old + clip(V - V_old, -eps, eps); L_V = mean(max((V - R)^2, (V_clip - R)^2))
          const auto v_clipped = b_old_v + torch::clamp(value - b_old_v, -eps, eps);
          value_loss = torch::max((value - b_ret).pow(2), (v_clipped - b_ret).pow(2)).mean();
        } else {
          value_loss = (value - b_ret).pow(2).mean();
        }
        const auto entropy = Entropy(log_std, mb).mean();
        // L = L_clip + c_v L_V - c_e H (+ w L_adapt in the student phase)
        loss = surrogate + im.ppo.value_loss_coef() * value_loss - im.ppo.entropy_coef() * entropy;
        if (adapter_loss.defined()) {
          loss = loss + im.ppo.adapter_loss_weight() * adapter_loss;
          stats.adapter_loss += adapter_loss.item<double>();
        }
        // KL(old || new) of the diagonal Gaussians, for the adaptive schedule:
        // sum(log(s_new / s_old) + (s_old^2 + (mu_old - mu_new)^2) / (2 s_new^2) - 1/2)
        {
          torch::NoGradGuard guard;
          const auto& old_log_std = im.acting_student() ? rollout_student_log_std : rollout_teacher_log_std;
          const auto kl = (log_std.detach() - old_log_std +
                           (torch::exp(2 * old_log_std) + (b_old_mu - mu.detach()).pow(2)) /
                               (2 * torch::exp(2 * log_std.detach())) - 0.5)
                              .sum(-1)
                              .mean()
                              .item<double>();
          stats.kl += kl;
          epoch_kl += kl;
          ++epoch_batches;
          stats.clip_fraction += ((ratio - 1.0).abs() > eps).to(torch::kFloat32).mean().item<double>();
        }
        stats.surrogate_loss += surrogate.item<double>();
        stats.value_loss += value_loss.item<double>();
        stats.entropy += entropy.item<double>();
      }
      im.optimizer->zero_grad();
      loss.backward();
      // param_groups()[0].params(): Optimizer::parameters() warns (deprecated) on every call.
      torch::nn::utils::clip_grad_norm_(im.optimizer->param_groups()[0].params(), im.ppo.max_grad_norm());
      im.optimizer->step();
      ++batches;
    }
    // Adaptive schedule, once per epoch on its mean KL (per-minibatch
    // adaptation oscillates by 1.5^minibatches within one update):
    // lr / 1.5 when KL > 2 KL*, lr * 1.5 when KL < KL* / 2.
    if (im.ppo.schedule() == config::PpoConfig::ADAPTIVE_KL && epoch_batches > 0) {
      const double kl = epoch_kl / epoch_batches;
      double lr = im.learning_rate;
      if (kl > 2.0 * im.ppo.desired_kl()) lr = std::max(im.ppo.min_learning_rate(), lr / 1.5);
      if (kl < 0.5 * im.ppo.desired_kl()) lr = std::min(im.ppo.max_learning_rate(), lr * 1.5);
      im.SetLearningRate(lr);
    }
  }
  const double inv = batches > 0 ? 1.0 / batches : 0.0;
  stats.surrogate_loss *= inv;
  stats.value_loss *= inv;
  stats.entropy *= inv;
  stats.adapter_loss *= inv;
  stats.imitation_loss *= inv;
  stats.kl *= inv;
  stats.clip_fraction *= inv;
  stats.learning_rate = im.learning_rate;
  stats.action_std = torch::exp(im.acting_student() ? im.student_log_std : im.teacher_log_std).mean().item<double>();
  stats.samples = total;
  im.step = 0;
  return stats;
}

void RmaLearner::Sample(const ObsBatch& obs, int rows, float* actions, float* log_prob, float* values) {
  auto& im = *impl_;
  torch::NoGradGuard guard;
  SetBlasThreads(1);
  const int64_t n = rows;
  torch::Tensor mu, log_std;
  if (im.acting_student()) {
    const auto s = im.student_norm->Normalize(FromHost(obs.student, n, im.dims.student_obs));
    mu = im.StudentMean(s, im.AdapterLatent(s));
    log_std = im.student_log_std;
  } else {
    const auto t = im.teacher_norm->Normalize(FromHost(obs.teacher, n, im.dims.teacher_obs));
    torch::Tensor p;
    if (im.dims.privileged_obs > 0) p = im.privileged_norm->Normalize(FromHost(obs.privileged, n, im.dims.privileged_obs));
    mu = im.TeacherMean(t, p);
    log_std = im.teacher_log_std;
  }
  // a ~ N(mu, std^2)
  const auto a = (mu + torch::exp(log_std) * torch::randn(mu.sizes(), im.generator, mu.options())).contiguous();
  const size_t act_bytes = sizeof(float) * n * im.dims.actions;
  if (actions != nullptr) std::memcpy(actions, a.data_ptr<float>(), act_bytes);
  if (log_prob != nullptr) std::memcpy(log_prob, LogProb(a, mu, log_std).contiguous().data_ptr<float>(), sizeof(float) * n);
  if (values != nullptr) {
    const auto c = im.critic_norm->Normalize(FromHost(obs.critic, n, im.dims.critic_obs));
    std::memcpy(values, im.critic->forward(c).squeeze(-1).contiguous().data_ptr<float>(), sizeof(float) * n);
  }
}

void RmaLearner::AddSegment(int column, const RolloutSegment& seg) {
  auto& im = *impl_;
  const int64_t t_len = im.ppo.rollout_length(), n_all = im.num_envs;
  if (seg.steps != t_len) ThrowError("learner: segment has {} steps, the rollout length is {}", seg.steps, t_len);
  if (seg.envs < 1 || column < 0 || column + seg.envs > n_all) {
    ThrowError("learner: segment of {} envs at column {} does not fit {} columns", seg.envs, column, n_all);
  }
  if (seg.teacher == nullptr || seg.critic == nullptr || seg.actions == nullptr ||
      seg.log_prob == nullptr || seg.rewards == nullptr || seg.terminated == nullptr || seg.truncated == nullptr ||
      seg.last_critic == nullptr || (im.dims.privileged_obs > 0 && seg.privileged == nullptr) ||
      (im.has_student() && seg.student == nullptr && seg.student_sum == nullptr) || (seg.num_final > 0 && (seg.final_index == nullptr || seg.final_critic == nullptr))) {
    ThrowError("learner: segment is missing an array");
  }
  // Every check before anything changes: a rejected segment leaves no trace.
  if (im.has_student() && seg.student == nullptr &&
      !(im.phase == TrainConfig::TEACHER && seg.student_sum != nullptr && seg.student_sum_sq != nullptr)) {
    ThrowError("learner: phase {} trains on student observations and the segment has none",
               TrainConfig::Phase_Name(im.phase));
  }
  for (int k = 0; k < seg.num_final; ++k) {
    const int idx = seg.final_index[k];
    if (idx < 0 || idx >= seg.steps * seg.envs) ThrowError("learner: segment final_index {} outside [0, {})", idx, seg.steps * seg.envs);
  }
  torch::NoGradGuard guard;
  const int64_t t = t_len, n = seg.envs, rows = t * n;
  const auto cols = torch::indexing::Slice(column, column + n);
  // [T*n, d] raw -> normalized [T, n, d] into the storage columns.
  auto store = [&](const float* raw, int dim, Normalizer& norm, Impl::PendingStats& pending, torch::Tensor& storage) {
    const auto x = FromHost(raw, rows, dim);
    pending.Add(x);
    const auto xn = norm->Normalize(x);
    storage.index_put_({torch::indexing::Slice(), cols}, xn.reshape({t, n, dim}));
    return xn;
  };
  store(seg.teacher, im.dims.teacher_obs, im.teacher_norm, im.pending_teacher, im.s_teacher);
  const auto critic_n = store(seg.critic, im.dims.critic_obs, im.critic_norm, im.pending_critic, im.s_critic);
  if (im.dims.privileged_obs > 0) store(seg.privileged, im.dims.privileged_obs, im.privileged_norm, im.pending_privileged, im.s_privileged);
  if (im.has_student()) {
    if (seg.student != nullptr) {
      store(seg.student, im.dims.student_obs, im.student_norm, im.pending_student, im.s_student);
    } else {
      // The teacher phase trains nothing on student inputs: statistics suffice.
      im.pending_student.AddSums(seg.student_sum, seg.student_sum_sq, im.dims.student_obs, static_cast<double>(rows));
    }
  }
  const int a = im.dims.actions;
  im.s_actions.index_put_({torch::indexing::Slice(), cols}, FromHost(seg.actions, rows, a).reshape({t, n, a}));
  im.s_log_prob.index_put_({torch::indexing::Slice(), cols}, FromHost(seg.log_prob, rows, 1).reshape({t, n}));
  // Values under the current critic.
  const auto v = im.critic->forward(critic_n).squeeze(-1).reshape({t, n}).contiguous();
  im.s_values.index_put_({torch::indexing::Slice(), cols}, v);
  const float* vp = v.data_ptr<float>();
  for (int64_t s = 0; s < t; ++s) {
    for (int64_t i = 0; i < n; ++i) {
      const size_t dst = static_cast<size_t>(s * n_all + column + i), src = static_cast<size_t>(s * n + i);
      im.values[dst] = vp[src];
      im.rewards[dst] = static_cast<float>(seg.rewards[src] * im.ppo.reward_scale());
      im.dones[dst] = (seg.terminated[src] || seg.truncated[src]) ? 1 : 0;
    }
  }
  if (seg.num_final > 0) {
    // Time-outs bootstrap: r_t += gamma V(s_final).
    const auto vf = im.critic->forward(im.critic_norm->Normalize(FromHost(seg.final_critic, seg.num_final, im.dims.critic_obs)))
                        .squeeze(-1).contiguous();
    const float* fp = vf.data_ptr<float>();
    for (int k = 0; k < seg.num_final; ++k) {
      const int idx = seg.final_index[k];
      if (!seg.truncated[idx] || seg.terminated[idx]) continue;
      const size_t dst = static_cast<size_t>((idx / n) * n_all + column + idx % n);
      im.rewards[dst] += static_cast<float>(im.ppo.gamma() * fp[k]);
    }
  }
  const auto vl = im.critic->forward(im.critic_norm->Normalize(FromHost(seg.last_critic, n, im.dims.critic_obs)))
                      .squeeze(-1).contiguous();
  std::memcpy(&im.segment_last_values[column], vl.data_ptr<float>(), sizeof(float) * n);
  im.segment_columns += static_cast<int>(n);
}

int RmaLearner::segment_columns() const { return impl_->segment_columns; }

std::vector<float> RmaLearner::OffPolicyWeightsForTesting() const {
  const auto& w = impl_->last_off_policy_weight;
  if (!w.defined()) return {};
  const auto c = w.contiguous();
  return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
}

UpdateStats RmaLearner::UpdateFromSegments() {
  auto& im = *impl_;
  if (im.segment_columns != im.num_envs) {
    ThrowError("learner: update with {} of {} columns filled", im.segment_columns, im.num_envs);
  }
  // The KL of the adaptive schedule measures how far this update moves the
  // policy, as in the embedded trainer (where the rollout policy is the
  // pre-update one): the pre-update means, not those of the policy version
  // that acted the chunks (they do not carry them). (The ratio keeps the
  // behaviour log-probabilities: that is the off-policy correction.)
  if (im.phase != TrainConfig::ADAPTER) {
    torch::NoGradGuard guard;
    const int64_t total = static_cast<int64_t>(im.ppo.rollout_length()) * im.num_envs;
    auto flat = [&](const torch::Tensor& x) { return x.defined() ? x.reshape({total, -1}) : x; };
    const auto mu = im.acting_student()
                        ? im.StudentMean(flat(im.s_student), im.AdapterLatent(flat(im.s_student)))
                        : im.TeacherMean(flat(im.s_teacher), flat(im.s_privileged));
    im.s_mu.copy_(mu.reshape(im.s_mu.sizes()));
    if (im.ppo.decoupled_off_policy()) {
      // The proximal policy is the pre-update one, on the learner's own
      // normalization: the ratio starts at 1 and the lag moves into weights.
      const auto log_std = im.acting_student() ? im.student_log_std : im.teacher_log_std;
      const auto prox = LogProb(flat(im.s_actions), mu, log_std).reshape(im.s_log_prob.sizes());
      im.s_off_policy_weight = torch::exp(prox - im.s_log_prob).clamp_max(im.ppo.max_off_policy_weight());
      im.s_log_prob.copy_(prox);
    }
  }
  const UpdateStats stats = UpdateWithLastValues(im.segment_last_values);
  im.pending_teacher.MergeInto(im.teacher_norm);
  im.pending_critic.MergeInto(im.critic_norm);
  im.pending_privileged.MergeInto(im.privileged_norm);
  im.pending_student.MergeInto(im.student_norm);
  im.segment_columns = 0;
  return stats;
}

void RmaLearner::ActDeterministic(const ObsBatch& obs, bool student, float* actions) {
  auto& im = *impl_;
  torch::NoGradGuard guard;
  SetBlasThreads(1);
  const int64_t n = im.num_envs;
  torch::Tensor mu;
  if (student) {
    HEFT_CHECK(im.has_student());
    const auto s = im.student_norm->Normalize(FromHost(obs.student, n, im.dims.student_obs));
    mu = im.StudentMean(s, im.AdapterLatent(s));
  } else {
    const auto t = im.teacher_norm->Normalize(FromHost(obs.teacher, n, im.dims.teacher_obs));
    torch::Tensor p;
    if (im.dims.privileged_obs > 0) p = im.privileged_norm->Normalize(FromHost(obs.privileged, n, im.dims.privileged_obs));
    mu = im.TeacherMean(t, p);
  }
  std::memcpy(actions, mu.contiguous().data_ptr<float>(), sizeof(float) * n * im.dims.actions);
}

namespace {

HostTensor ToHost(const torch::Tensor& t) {
  HostTensor h;
  const auto c = t.detach().to(torch::kFloat32).contiguous();
  h.shape.assign(c.sizes().begin(), c.sizes().end());
  h.data.assign(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
  return h;
}

void FromHostInto(const HostTensor& h, torch::Tensor& t, const std::string& name, const std::string& source) {
  const std::vector<int64_t> want(t.sizes().begin(), t.sizes().end());
  if (h.shape != want) {
    ThrowError("{}: tensor '{}' has {} values in shape of rank {}, the network expects {} (different network sizes or "
               "observation layout?)",
               source, name, h.data.size(), h.shape.size(), t.numel());
  }
  torch::NoGradGuard guard;
  t.copy_(torch::from_blob(const_cast<float*>(h.data.data()), want, torch::kFloat32));
}

template <typename Module>
void Export(const std::string& prefix, const Module& m, std::map<std::string, HostTensor>* out) {
  if (!m) return;
  for (const auto& p : m->named_parameters()) (*out)[prefix + p.key()] = ToHost(p.value());
  for (const auto& b : m->named_buffers()) (*out)[prefix + b.key()] = ToHost(b.value());
}

template <typename Module>
void Import(const std::string& prefix, Module& m, const std::map<std::string, HostTensor>& in, const std::string& source) {
  if (!m) return;
  auto load = [&](const std::string& key, torch::Tensor t) {
    const auto it = in.find(prefix + key);
    if (it == in.end()) ThrowError("{}: checkpoint has no tensor '{}'", source, prefix + key);
    FromHostInto(it->second, t, prefix + key, source);
  };
  for (auto& p : m->named_parameters()) load(p.key(), p.value());
  for (auto& b : m->named_buffers()) load(b.key(), b.value());
}

}  // namespace

std::map<std::string, HostTensor> RmaLearner::ExportTensors(bool with_optimizer_state) const {
  const auto& im = *impl_;
  std::map<std::string, HostTensor> out;
  Export("teacher_actor.", im.teacher_actor, &out);
  Export("student_actor.", im.student_actor, &out);
  Export("critic.", im.critic, &out);
  Export("encoder.", im.encoder, &out);
  Export("adapter.", im.adapter, &out);
  Export("teacher_norm.", im.teacher_norm, &out);
  Export("student_norm.", im.student_norm, &out);
  Export("privileged_norm.", im.privileged_norm, &out);
  Export("critic_norm.", im.critic_norm, &out);
  out["teacher_log_std"] = ToHost(im.teacher_log_std);
  out["student_log_std"] = ToHost(im.student_log_std);
  out["learning_rate"] = HostTensor{{1}, {static_cast<float>(im.learning_rate)}};
  if (with_optimizer_state) {
    // Adam's moments and step counts, by parameter name, for the phase they
    // belong to: a resumed run goes on with them.
    out["optimizer.phase"] = HostTensor{{1}, {static_cast<float>(im.optimizer_phase)}};
    for (const auto& [name, p] : im.optimized) {
      // Before its first step a tensor has no state: zeros, step 0.
      const torch::optim::AdamParamState* state = im.AdamStateOf(p);
      const torch::Tensor zeros = state != nullptr ? torch::Tensor() : torch::zeros_like(p);
      out["optimizer.exp_avg." + name] = ToHost(state != nullptr ? state->exp_avg() : zeros);
      out["optimizer.exp_avg_sq." + name] = ToHost(state != nullptr ? state->exp_avg_sq() : zeros);
      out["optimizer.step." + name] = HostTensor{{1}, {static_cast<float>(state != nullptr ? state->step() : 0)}};
    }
  }
  return out;
}

void RmaLearner::ImportTensors(const std::map<std::string, HostTensor>& in, const std::string& source,
                               bool with_optimizer_state) {
  auto& im = *impl_;
  Import("teacher_actor.", im.teacher_actor, in, source);
  Import("student_actor.", im.student_actor, in, source);
  Import("critic.", im.critic, in, source);
  Import("encoder.", im.encoder, in, source);
  Import("adapter.", im.adapter, in, source);
  Import("teacher_norm.", im.teacher_norm, in, source);
  Import("student_norm.", im.student_norm, in, source);
  Import("privileged_norm.", im.privileged_norm, in, source);
  Import("critic_norm.", im.critic_norm, in, source);
  for (auto* pair : {&im.teacher_log_std, &im.student_log_std}) {
    const std::string name = pair == &im.teacher_log_std ? "teacher_log_std" : "student_log_std";
    const auto it = in.find(name);
    if (it == in.end()) ThrowError("{}: checkpoint has no tensor '{}'", source, name);
    FromHostInto(it->second, *pair, name, source);
  }
  if (const auto it = in.find("learning_rate"); it != in.end() && !it->second.data.empty()) {
    im.learning_rate = it->second.data[0];
  }
  im.MakeOptimizer();
  if (!with_optimizer_state) return;
  const auto phase_it = in.find("optimizer.phase");
  if (phase_it == in.end() || phase_it->second.data.size() != 1 ||
      static_cast<int>(phase_it->second.data[0]) != static_cast<int>(im.phase)) {
    return;  // none stored (an older checkpoint, a deployable one) or another phase's
  }
  for (const auto& [name, p] : im.optimized) {
    const auto m = in.find("optimizer.exp_avg." + name), v = in.find("optimizer.exp_avg_sq." + name),
               st = in.find("optimizer.step." + name);
    if (m == in.end() || v == in.end() || st == in.end() || st->second.data.size() != 1 ||
        !(st->second.data[0] >= 0)) {
      ThrowError("{}: checkpoint has optimizer state for phase {} but none (or a broken one) for parameter '{}'",
                 source, TrainConfig::Phase_Name(im.phase), name);
    }
    const auto step = static_cast<int64_t>(st->second.data[0]);
    torch::Tensor exp_avg = torch::zeros_like(p), exp_avg_sq = torch::zeros_like(p);
    FromHostInto(m->second, exp_avg, "optimizer.exp_avg." + name, source);
    FromHostInto(v->second, exp_avg_sq, "optimizer.exp_avg_sq." + name, source);
    if (step > 0) im.SetAdamState(p, step, exp_avg, exp_avg_sq);
  }
  im.optimizer_restored = true;
}

bool RmaLearner::optimizer_state_restored() const { return impl_->optimizer_restored; }

std::map<std::string, HostTensor> RmaLearner::ExportDeployable() const {
  const auto& im = *impl_;
  HEFT_CHECK(im.has_student(), "no student to export");
  std::map<std::string, HostTensor> out;
  Export("student_actor.", im.student_actor, &out);
  Export("adapter.", im.adapter, &out);
  Export("student_norm.", im.student_norm, &out);
  return out;
}

double RmaLearner::ClippedSurrogate(const std::vector<float>& log_prob, const std::vector<float>& old_log_prob,
                                    const std::vector<float>& advantages, double clip) {
  const auto lp = torch::tensor(log_prob), old = torch::tensor(old_log_prob), a = torch::tensor(advantages);
  return ClippedSurrogateLoss(torch::exp(lp - old), a, clip).item<double>();
}

double RmaLearner::AdapterLoss(const std::vector<float>& z_hat, const std::vector<float>& z, int latent_dim) {
  const int64_t rows = static_cast<int64_t>(z.size()) / latent_dim;
  return AdapterLossOf(torch::tensor(z_hat).reshape({rows, latent_dim}), torch::tensor(z).reshape({rows, latent_dim}))
      .item<double>();
}

}  // namespace heft

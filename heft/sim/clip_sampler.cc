#include "heft/sim/clip_sampler.h"

#include <algorithm>

#include "heft/common/error.h"

namespace heft {

ClipSampler::ClipSampler(const config::ResetConfig& config, int num_motions)
    : config_(config), failure_rate_(num_motions, 0.0), cumulative_(num_motions, 0.0) {
  HEFT_CHECK(num_motions > 0, "ClipSampler needs at least one motion");
  dirty_ = true;
  Rebuild();
}

int ClipSampler::Sample(Rng& rng) const {
  const int n = static_cast<int>(failure_rate_.size());
  if (config_.clip_sampling() == config::ResetConfig::UNIFORM) return static_cast<int>(rng.UniformInt(n));
  const double u = rng.Uniform() * cumulative_.back();
  const auto it = std::upper_bound(cumulative_.begin(), cumulative_.end(), u);
  return std::min<int>(n - 1, static_cast<int>(it - cumulative_.begin()));
}

void ClipSampler::Record(int motion, bool failed) {
  // Exponential moving average of the failure indicator.
  const double a = config_.failure_rate_decay();
  failure_rate_[motion] = a * failure_rate_[motion] + (1.0 - a) * (failed ? 1.0 : 0.0);
  dirty_ = true;
}

void ClipSampler::Rebuild() {
  if (!dirty_) return;
  double sum = 0;
  for (size_t i = 0; i < failure_rate_.size(); ++i) {
    // weight = failure rate + floor (the floor keeps every clip in play).
    sum += failure_rate_[i] + config_.failure_weight_floor() + 1e-12;
    cumulative_[i] = sum;
  }
  dirty_ = false;
}

double ClipSampler::probability(int motion) const {
  const int n = static_cast<int>(failure_rate_.size());
  if (config_.clip_sampling() == config::ResetConfig::UNIFORM) return 1.0 / n;
  const double prev = motion > 0 ? cumulative_[motion - 1] : 0.0;
  return (cumulative_[motion] - prev) / cumulative_.back();
}

}  // namespace heft

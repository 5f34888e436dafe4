// Chooses which motion an episode starts from: uniformly, or weighted by
// each motion's recent failure rate (so hard clips are revisited).
//
// Thread safety: Sample() is const and may run concurrently; Record() and
// Rebuild() must not overlap with Sample(). The vector env records episode
// outcomes serially, in env order, between parallel phases, which keeps
// results independent of thread count.
#pragma once

#include <vector>

#include "heft/common/rng.h"
#include "heft/env.pb.h"

namespace heft {

class ClipSampler {
 public:
  ClipSampler(const config::ResetConfig& config, int num_motions);

  // Index of a motion.
  int Sample(Rng& rng) const;

  // Records an episode outcome; failure = early termination.
  void Record(int motion, bool failed);

  // Recomputes the sampling weights after Record() calls.
  void Rebuild();

  double failure_rate(int motion) const { return failure_rate_[motion]; }
  // Probability of sampling `motion` under the current weights.
  double probability(int motion) const;

 private:
  config::ResetConfig config_;
  std::vector<double> failure_rate_;
  std::vector<double> cumulative_;
  bool dirty_ = false;
};

}  // namespace heft

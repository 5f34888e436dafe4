// Generalized advantage estimation over a rollout stored [T][N] (time-major).
#pragma once

#include <cstdint>
#include <vector>

namespace heft {

// For t = T-1 .. 0 and each env n:
//   delta_t = r_t + gamma * V_{t+1} * (1 - done_t) - V_t
//   A_t     = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}
//   R_t     = A_t + V_t
// where V_T = last_values (the value of the state after the rollout, so
// advantages carry across rollout boundaries) and done_t marks the end of an
// episode at step t (termination or time-out). Time-outs bootstrap through
// the reward: the caller adds gamma * V(s_final) to r_t of a time-out step
// (rsl_rl), so a time-out cuts the trace without losing the tail value.
void ComputeGae(int steps, int envs, const float* rewards, const float* values, const uint8_t* dones,
                const float* last_values, double gamma, double lambda, float* advantages, float* returns);

}  // namespace heft

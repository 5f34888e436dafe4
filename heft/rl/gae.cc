#include "heft/rl/gae.h"

#include <cstddef>

namespace heft {

void ComputeGae(int steps, int envs, const float* rewards, const float* values, const uint8_t* dones,
                const float* last_values, double gamma, double lambda, float* advantages, float* returns) {
  for (int n = 0; n < envs; ++n) {
    double next_value = last_values[n];
    double next_advantage = 0.0;
    for (int t = steps - 1; t >= 0; --t) {
      const size_t i = static_cast<size_t>(t) * envs + n;
      const double not_done = dones[i] ? 0.0 : 1.0;
      // delta_t = r_t + gamma V_{t+1} (1 - d_t) - V_t
      const double delta = rewards[i] + gamma * next_value * not_done - values[i];
      // A_t = delta_t + gamma lambda (1 - d_t) A_{t+1}
      const double advantage = delta + gamma * lambda * not_done * next_advantage;
      advantages[i] = static_cast<float>(advantage);
      // R_t = A_t + V_t
      returns[i] = static_cast<float>(advantage + values[i]);
      next_value = values[i];
      next_advantage = advantage;
    }
  }
}

}  // namespace heft

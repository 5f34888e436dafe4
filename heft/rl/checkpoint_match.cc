#include "heft/rl/checkpoint_match.h"

#include <algorithm>
#include <vector>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "heft/common/error.h"
#include "heft/sim/action_map.h"

namespace heft {

// Throws naming the first observation group whose layout differs.
void CheckCheckpointMatches(const config::CheckpointManifest& m, const RobotModel& robot, const EnvObsLayouts& l,
                            const std::string& path, const config::EnvConfig* env) {
  if (m.robot() != robot.name()) {
    ThrowError("{}: checkpoint is for robot '{}', the config trains '{}'", path, m.robot(), robot.name());
  }
  const int num_joints = robot.num_joints();
  const std::pair<const char*, std::pair<std::string, std::string>> groups[] = {
      {"student", {m.student_layout(), l.student.Describe()}},
      {"teacher", {m.teacher_layout(), l.teacher.Describe()}},
      {"privileged", {m.privileged_layout(), l.privileged.Describe()}},
      {"critic", {m.critic_layout(), l.critic.Describe()}}};
  for (const auto& [name, pair] : groups) {
    if (pair.first != pair.second) {
      // First differing block.
      size_t i = 0;
      while (i < pair.first.size() && i < pair.second.size() && pair.first[i] == pair.second[i]) ++i;
      const size_t b = pair.first.rfind(", ", i) == std::string::npos ? 0 : pair.first.rfind(", ", i) + 2;
      ThrowError("{}: {} observation layout differs from the config: checkpoint has '{}...', config gives '{}...'",
                 path, name, pair.first.substr(b, 60), pair.second.substr(b, 60));
    }
  }
  if (m.num_joints() != num_joints) {
    ThrowError("{}: checkpoint is for {} joints, the config's robot has {}", path, m.num_joints(), num_joints);
  }
  if (env != nullptr) {
    CheckActionConfigMatches(m.config().env_config().action(), env->action(), path);
    // The latent a later phase regresses, or a resumed phase goes on with, is
    // the checkpoint encoder's: it must see the same inputs.
    // (A set of blocks: the order they are listed in does not matter.)
    std::vector<std::string> trained(m.config().env_config().observation().encoder_hidden_blocks().begin(),
                                     m.config().env_config().observation().encoder_hidden_blocks().end());
    std::vector<std::string> now(env->observation().encoder_hidden_blocks().begin(),
                                 env->observation().encoder_hidden_blocks().end());
    std::sort(trained.begin(), trained.end());
    std::sort(now.begin(), now.end());
    if (trained != now) {
      ThrowError("{}: field config.env_config.observation.encoder_hidden_blocks: the checkpoint's encoder was trained "
                 "with [{}] hidden, the config hides [{}]",
                 path, fmt::join(trained, ", "), fmt::join(now, ", "));
    }
  }
}

}  // namespace heft

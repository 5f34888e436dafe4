#include "heft/motion/human_motion.h"

namespace heft {

int HumanMotion::JointIndex(const std::string& joint) const {
  for (size_t i = 0; i < joint_names.size(); ++i) {
    if (joint_names[i] == joint) return static_cast<int>(i);
  }
  return -1;
}

}  // namespace heft
